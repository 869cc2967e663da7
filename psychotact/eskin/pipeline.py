"""The live e-skin pipeline: one stream of samples (a port, the simulated hand, a
recording), the detector, the ring buffer, the reader thread.

What the UI and a session use at real time: ``contacts()``, ``active_pads()``
and ``status()`` are cheap snapshots to poll at 10-30 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from psychotact.errors import InputError
from psychotact.eskin.detector import ContactDetector
from psychotact.eskin.frames import PROFILES, FrameProfile
from psychotact.eskin.loop import ClosedLoop
from psychotact.eskin.reader import Reader, Samples
from psychotact.eskin.recording import RecordingWriter
from psychotact.eskin.ringbuffer import RingBuffer
from psychotact.eskin.samples import RecordedSamples, SerialSamples, SimulatedSamples
from psychotact.eskin.simulator import HandNoise, ScheduledContact, SimulatedHand
from psychotact.files.tomlfile import load_model
from psychotact.model.detector import DetectorSettings
from psychotact.model.protocol import Contact


def profile_named(name: str) -> FrameProfile:
    """A packaged profile by name, or a TOML file of ``FrameProfile`` fields by path."""
    if name in PROFILES:
        return PROFILES[name]
    if name.endswith(".toml"):
        path = Path(name).expanduser()
        if not path.exists():
            raise InputError("no such e-skin profile file", where=str(path))
        return load_model(FrameProfile, path)
    raise InputError(
        f"unknown e-skin profile {name!r} (profiles: {', '.join(PROFILES)}, or a .toml file)",
        where="eskin_profile",
    )


@dataclass(frozen=True)
class PipelineStatus:
    label: str
    phase: str  # offset | baseline | detect
    progress: float  # of the hands-off calibration, 0-1
    frames: int
    dropped: int
    corrupt: int
    latency_p50_ms: float | None
    latency_p99_ms: float | None
    noise_v: np.ndarray | None  # per-sensor baseline noise (std), once calibrated
    error: str | None
    event: str = "peak"  # the detector's contact events: peak (thesis) or onset

    def line(self) -> str:
        parts = [f"{self.label} ({self.event} events)"]
        if self.phase != "detect":
            parts.append(f"hands off: {self.phase} {100 * self.progress:.0f} %")
        parts.append(f"frames {self.frames}  dropped {self.dropped}  corrupt {self.corrupt}")
        if self.latency_p99_ms is not None:
            parts.append(
                f"loop latency p50 {self.latency_p50_ms:.2f} ms  p99 {self.latency_p99_ms:.2f} ms"
            )
        if self.error:
            parts.append(self.error)
        return "  |  ".join(parts)


class Pipeline:
    def __init__(
        self, samples: Samples, label: str, settings: DetectorSettings | None = None
    ) -> None:
        self.samples = samples
        self.label = label
        rate = samples.profile.sample_rate_hz
        settings = (settings or DetectorSettings()).model_copy(update={"sample_rate_hz": rate})
        self.detector = ContactDetector(settings, channels=samples.profile.channels)
        self.ring = RingBuffer(channels=samples.profile.channels)
        self.reader = Reader(samples, self.detector, self.ring)

    @classmethod
    def simulated(
        cls,
        seed: int = 0,
        realtime: bool = True,
        noise: HandNoise | None = None,
        settings: DetectorSettings | None = None,
    ) -> Pipeline:
        hand = SimulatedHand(seed=seed, noise=noise or HandNoise(), keep_log=False)
        return cls(
            SimulatedSamples(hand, realtime=realtime),
            f"e-skin: simulated hand (seed {seed})",
            settings,
        )

    @classmethod
    def open(
        cls,
        url: str,
        profile: str | FrameProfile = "default",
        settings: DetectorSettings | None = None,
    ) -> Pipeline:
        """``sim://[?seed=N&dead=1,2&noisy=3]``, ``replay://FOLDER[?fast=1]`` or a pyserial URL."""
        prof = profile if isinstance(profile, FrameProfile) else profile_named(profile)
        if url.startswith("sim://"):
            q = _query(url)
            noise = HandNoise(dead=_ids(q, "dead", url), noisy=_ids(q, "noisy", url))
            return cls.simulated(seed=_int(q, "seed", url), noise=noise, settings=settings)
        if url.startswith("replay://"):
            folder = url.removeprefix("replay://").split("?")[0]
            fast = _query(url).get("fast", "0") not in ("0", "")
            return cls.replay(Path(folder).expanduser(), realtime=not fast, settings=settings)
        return cls(SerialSamples(url, prof), f"e-skin: {url}", settings)

    @classmethod
    def replay(
        cls, folder: Path, realtime: bool = True, settings: DetectorSettings | None = None
    ) -> Pipeline:
        return cls(
            RecordedSamples(folder, realtime), f"e-skin: replay {Path(folder).name}", settings
        )

    @property
    def loop(self) -> ClosedLoop | None:
        return self.reader.loop

    @loop.setter
    def loop(self, value: ClosedLoop | None) -> None:
        self.reader.loop = value

    def start(self) -> None:
        self.reader.start()

    def stop(self) -> None:
        self.reader.stop()
        loop = self.loop
        if loop is not None:
            loop.stop()

    def play(self, contact: Contact, label: str = "") -> ScheduledContact:
        if not isinstance(self.samples, SimulatedSamples):
            raise InputError("only the simulated hand can play a contact script", where=self.label)
        return self.samples.play(contact, label)

    def recalibrate(self) -> None:
        self.reader.recalibrate()

    def configure(self, settings: DetectorSettings) -> None:
        """New detector settings; the pads go off and a new hands-off baseline starts."""
        loop = self.loop
        if loop is not None:
            loop.stop()
        self.detector = ContactDetector(settings, channels=self.samples.profile.channels)
        self.reader.replace_detector(self.detector)

    def record(self, folder: Path) -> Path:
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
        path = Path(folder) / f"rec-{stamp}"
        self.reader.set_recorder(
            RecordingWriter(path, self.samples.profile, self.detector.settings)
        )
        return path

    def stop_recording(self) -> None:
        self.reader.set_recorder(None)

    @property
    def recording(self) -> bool:
        return self.reader.recorder is not None

    def contacts(self) -> np.ndarray:
        return self.ring.contacts_now()

    def faults(self) -> dict[int, str]:
        """Sensors excluded as faulty (sensor -> why), until a new baseline."""
        return dict(self.reader.health.faulted)

    def describe_faults(self, sensors: list[int]) -> str:
        return self.reader.health.describe(sensors)

    def reading(self) -> bool:
        """The reader takes frames (its detector compiled)."""
        return self.reader.reading.is_set()

    def silent_s(self) -> float:
        """Seconds the e-skin is proven silent: reads found nothing since its newest block
        (0 until the reader reads: while its detector compiles the frames wait, they are
        not missing; 0 while the reader, descheduled, has not looked)."""
        if not self.reading():
            return 0.0
        return self.reader.silent_s()

    def reset_lag(self) -> None:
        """From now on, :meth:`worst_lag_s` counts afresh (a live trial's start)."""
        self.reader.reset_lag()

    def worst_lag_s(self) -> float:
        """Since :meth:`reset_lag`, how far behind its frames the reader ran at worst (real
        seconds: a frame's time to the end of its block's processing)."""
        return self.reader.worst_lag_s

    def active_pads(self) -> frozenset[int]:
        loop = self.loop  # read once (here and in status): a trial's worker sets it meanwhile
        return loop.active_pads if loop is not None else frozenset()

    def status(self) -> PipelineStatus:
        st = self.samples.stats
        loop = self.loop
        lat = loop.latency_summary() if loop is not None else None
        cal = self.detector.calibration
        error = self.reader.error or self.samples.error
        if loop is not None and loop.last_error:
            error = f"stimulator: {loop.last_error}"
        if error is None and self.reader.health.faulted:
            error = f"excluded: {self.reader.health.describe()}"
        return PipelineStatus(
            label=self.label,
            event=self.detector.settings.event,
            phase=self.detector.phase,
            progress=self.detector.calibration_progress,
            frames=st.frames,
            dropped=st.dropped,
            corrupt=st.corrupt,
            latency_p50_ms=lat[0] if lat else None,
            latency_p99_ms=lat[1] if lat else None,
            noise_v=None if cal is None else cal.noise_v.copy(),
            error=error,
        )


def _query(url: str) -> dict[str, str]:
    from urllib.parse import parse_qsl, urlsplit

    return dict(parse_qsl(urlsplit(url).query))


def _int(q: dict[str, str], key: str, url: str) -> int:
    try:
        return int(q.get(key, "0"))
    except ValueError:
        raise InputError(f"{key} must be a whole number, not {q[key]!r}", where=url) from None


def _ids(q: dict[str, str], key: str, url: str) -> tuple[int, ...]:
    raw = q.get(key, "")
    try:
        ids = tuple(int(x) for x in raw.split(",") if x.strip())
    except ValueError:
        raise InputError(
            f"{key} must be sensor numbers like 3,17, not {raw!r}", where=url
        ) from None
    bad = [i for i in ids if not 1 <= i <= 64]
    if bad:
        raise InputError(f"{key}: unknown sensor(s) {bad} (sensors are 1-64)", where=url)
    return ids
