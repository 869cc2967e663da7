"""What the three outlets are: names, types, channels and their descriptions (pure).

``psychotact-markers``: one string channel, irregular, a JSON object per event
(:mod:`psychotact.lsl.markers`). ``psychotact-eskin``: the 64 e-skin sensors, float32
volts at 2000 Hz, while a live or simulated hand runs. ``psychotact-stim``: 64 pads,
float32 mA, irregular: every change the stimulator acknowledged, the amplitude each
pad then runs (0: off).
"""

from __future__ import annotations

from dataclasses import dataclass

from psychotact.model.forearm import N_PADS, pad_position
from psychotact.model.hand import N_SENSORS, sensors

MARKERS = "psychotact-markers"
ESKIN = "psychotact-eskin"
STIM = "psychotact-stim"
ESKIN_RATE_HZ = 2000.0


@dataclass(frozen=True)
class Channel:
    label: str
    unit: str
    type: str
    where: dict[str, str]  # extra per-channel fields (region, electrode, row, column)


@dataclass(frozen=True)
class StreamSpec:
    name: str
    type: str
    channel_format: str  # pylsl's name: "string", "float32"
    rate_hz: float  # 0: irregular
    channels: tuple[Channel, ...]
    about: str  # the description's <about>

    @property
    def channel_count(self) -> int:
        return max(1, len(self.channels))


def source_id(subject: str, session: str, task: str, stream: str) -> str:
    """Stable for one session's stream, so a recorder reconnects to it after a restart."""
    return f"psychotact:sub-{subject}:ses-{session}:task-{task}:{stream}"


def markers_spec() -> StreamSpec:
    return StreamSpec(
        MARKERS,
        "Markers",
        "string",
        0.0,
        (Channel("marker", "", "Marker", {"format": "JSON object"}),),
        "one JSON object per session event: event, task, phase, trial, session_time, ...",
    )


def eskin_spec() -> StreamSpec:
    channels = tuple(
        Channel(
            f"S{s.id:02d}_{s.region.value}{s.index_in_region + 1}",
            "V",
            "Piezo",
            {"sensor": str(s.id), "region": s.region.value, "row": str(s.row), "col": str(s.col)},
        )
        for s in sensors()
    )
    assert len(channels) == N_SENSORS
    return StreamSpec(
        ESKIN,
        "EMG",  # the nearest LSL content type for a piezo skin's voltages
        "float32",
        ESKIN_RATE_HZ,
        channels,
        "e-skin of the prosthetic hand: 64 piezoelectric sensors, volts (DC offset kept)",
    )


def stim_spec() -> StreamSpec:
    channels = []
    for pad in range(1, N_PADS + 1):
        electrode, row, col = pad_position(pad)
        channels.append(
            Channel(
                f"P{pad:02d}_{electrode}_r{row}c{col}",
                "mA",
                "Stimulation",
                {"pad": str(pad), "electrode": electrode, "row": str(row), "col": str(col)},
            )
        )
    return StreamSpec(
        STIM,
        "Stimulation",
        "float32",
        0.0,
        tuple(channels),
        "electrotactile stimulation the box acknowledged: per pad the pulse amplitude it "
        "runs from this sample on (0: off); a sample at every acknowledged change",
    )
