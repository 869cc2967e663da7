"""One simulated-hand trial, accelerated: contact script -> signals -> detector -> mapping -> pads.

A ``HandTrialRunner`` is one continuous simulated hand and one detector,
calibrated once ("hands off"), as in a session; each ``run_trial`` plays one
class's contact script and returns what was detected and which pads the
mapping drives, with times from the trial start. Pure computation, no
threads, as fast as the CPU allows.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from psychotact.eskin.detector import EVENT_DTYPE, ContactDetector
from psychotact.eskin.simulator import GraspVariability, HandNoise, SensorTouch, SimulatedHand
from psychotact.eskin.strength import WINDOW_S, strength
from psychotact.model.default_mapping import default_mapping
from psychotact.model.detector import DetectorSettings
from psychotact.model.mapping import Mapping
from psychotact.model.protocol import Contact

_BLOCK = 2000


def intervals(
    events: np.ndarray, rate_hz: float, end_s: float
) -> dict[int, list[tuple[float, float]]]:
    """sensor -> [(on_s, off_s)] from contact changes; an open contact ends at ``end_s``."""
    out: dict[int, list[tuple[float, float]]] = {}
    open_at: dict[int, float] = {}
    for e in events:
        sid, t = int(e["sensor"]), float(e["sample"]) / rate_hz
        if e["contact"]:
            open_at[sid] = t
        elif sid in open_at:
            out.setdefault(sid, []).append((open_at.pop(sid), t))
    for sid, t in open_at.items():
        out.setdefault(sid, []).append((t, end_s))
    return {k: sorted(v) for k, v in sorted(out.items())}


@dataclass(frozen=True)
class TrialActivity:
    label: str
    rate_hz: float
    duration_s: float
    contact_start_s: float
    events: np.ndarray  # EVENT_DTYPE, samples from the trial start
    touches: tuple[SensorTouch, ...]  # scripted, times from the trial start
    mapping: Mapping
    # per event: its transient's peak |filtered signal| over the sensor's threshold (the
    # coding's descriptor, psychotact.eskin.strength)
    strengths: np.ndarray | None = None
    # the e-skin's samples (n x 64 volts) from the trial start (recordings, LSL)
    volts: np.ndarray | None = field(default=None, compare=False, repr=False)
    sensor_intervals: dict[int, list[tuple[float, float]]] = field(init=False)
    pad_intervals: dict[int, list[tuple[float, float]]] = field(init=False)
    pad_timeline: list[tuple[float, frozenset[int]]] = field(init=False)

    def __post_init__(self) -> None:
        sensor_iv = intervals(self.events, self.rate_hz, self.duration_s)
        object.__setattr__(self, "sensor_intervals", sensor_iv)
        timeline: list[tuple[float, frozenset[int]]] = [(0.0, frozenset())]
        state: set[int] = set()
        for e in self.events:
            sid = int(e["sensor"])
            state.add(sid) if e["contact"] else state.discard(sid)
            pads = self.mapping.pads_for(state)
            t = float(e["sample"]) / self.rate_hz
            if pads != timeline[-1][1]:
                if timeline[-1][0] == t:
                    timeline[-1] = (t, pads)
                else:
                    timeline.append((t, pads))
        object.__setattr__(self, "pad_timeline", timeline)
        pad_iv: dict[int, list[tuple[float, float]]] = {}
        for pad in sorted({p for _, ps in timeline for p in ps}):
            on: float | None = None
            for t, ps in timeline:
                if pad in ps and on is None:
                    on = t
                elif pad not in ps and on is not None:
                    pad_iv.setdefault(pad, []).append((on, t))
                    on = None
            if on is not None:
                pad_iv.setdefault(pad, []).append((on, self.duration_s))
        object.__setattr__(self, "pad_intervals", pad_iv)

    @property
    def contacted_sensors(self) -> frozenset[int]:
        return frozenset(t.sensor for t in self.touches)

    def pads_at(self, t: float) -> frozenset[int]:
        pads: frozenset[int] = frozenset()
        for when, ps in self.pad_timeline:
            if when > t:
                break
            pads = ps
        return pads


class HandTrialRunner:
    """``lead_jitter_s``: the experimenter starts each grasp a little after the trial
    begins, by an amount drawn afresh every trial (its own random stream, so whatever the
    class): when stimulation begins after the trial start says nothing about the class.

    ``grasp``: how one grasp differs from the next (default: the documented guesses of
    :class:`~psychotact.eskin.simulator.GraspVariability`; scale 0 plays every class's
    script exactly)."""

    def __init__(
        self,
        mapping: Mapping | None = None,
        seed: int = 0,
        settings: DetectorSettings | None = None,
        noise: HandNoise | None = None,
        lead_jitter_s: float = 0.4,
        grasp: GraspVariability | None = None,
    ) -> None:
        self.mapping = mapping or default_mapping()
        self.lead_jitter_s = lead_jitter_s
        self._lead = random.Random(f"lead:{seed}")
        self.hand = SimulatedHand(
            seed=seed, noise=noise or HandNoise(), grasp=grasp or GraspVariability()
        )
        self.detector = ContactDetector(settings)
        self.rate = self.hand.rate

    def _run(self, n: int, keep: list[np.ndarray] | None = None) -> np.ndarray:
        events = []
        for k in range(0, n, _BLOCK):
            volts = self.hand.profile.to_volts(self.hand.read(min(_BLOCK, n - k)))
            if keep is not None:
                keep.append(volts)
            events.append(self.detector.process(volts).events)
        return np.concatenate(events) if events else np.empty(0, EVENT_DTYPE)

    def _strengths(self, volts: np.ndarray, y0: np.ndarray, events: np.ndarray) -> np.ndarray:
        """Per event, its strength, from the trial's filtered signal up to the event."""
        cal, a = self.detector.calibration, self.detector.settings.alpha
        assert cal is not None
        # only the channels with an event are filtered (each channel's filter is its own)
        chans = np.unique(events["sensor"].astype(np.intp) - 1)
        x = volts[:, chans] - cal.offset[chans]
        zi = ((1.0 - a) * y0[chans])[None, :]
        y = lfilter([a], [1.0, -(1.0 - a)], x, axis=0, zi=zi)[0]
        column = {int(ch): i for i, ch in enumerate(chans)}
        w = round(WINDOW_S * self.rate)
        out = np.ones(len(events))
        for i, e in enumerate(events):
            k, ch = int(e["sample"]), int(e["sensor"]) - 1
            seg = y[max(0, k - w) : k + 1, column[ch]]
            out[i] = strength(seg, float(cal.t1[ch]), float(cal.t2[ch]))
        return out

    def calibrate(self) -> None:
        """The hands-off baseline: the detector's offset and baseline buffers."""
        s = self.detector.settings
        self.detector.reset()
        self._run(s.init_samples + s.baseline_samples)

    def run_trial(
        self,
        contact: Contact,
        label: str = "",
        pre_s: float = 0.2,
        post_s: float = 0.3,
        descriptors: bool = True,
    ) -> TrialActivity:
        """Play one contact script, ``pre_s`` plus the lead jitter after the trial start;
        detections and pad activity, times from the trial start. ``descriptors``: each
        event's strength too (only the intensity coding uses it)."""
        if self.detector.calibration is None:
            self.calibrate()
        pre_s += self._lead.uniform(0.0, self.lead_jitter_s)
        start = self.hand.sample
        t0 = start / self.rate
        log_from = len(self.hand.touch_log)
        self.hand.schedule(contact, t0 + pre_s, label)
        end_s = self.hand.idle_after_s + post_s
        n = round((end_s - t0) * self.rate)
        y0 = self.detector._st.y.copy()  # the filter's state where the trial begins
        kept: list[np.ndarray] = []
        events = self._run(n, kept).copy()
        events["sample"] -= start
        volts = np.concatenate(kept) if kept else np.empty((0, 0))
        strengths = self._strengths(volts, y0, events) if descriptors else None
        scripted = tuple(
            SensorTouch(t.sensor, t.onset_s - t0, t.release_s - t0, t.rise_s, t.pressure)
            for t in self.hand.touch_log[log_from:]
        )
        return TrialActivity(
            label,
            float(self.rate),
            n / self.rate,
            pre_s,
            events,
            scripted,
            self.mapping,
            strengths,
            volts if len(volts) else None,
        )
