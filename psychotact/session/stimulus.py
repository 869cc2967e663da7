"""Stimulus sources, and playing a presentation through the stimulator driver.

Sources make a :class:`StimulusPlan` per presentation:

* ``pads``: the protocol file's pad pattern for the class (or its contact's
  sensors through the mapping), onsets spread over ``spread_s``;
* ``sim-hand``: the simulated hand plays the class's contact script and the
  chapter-5 detector turns its synthetic piezo signals into contacts, which the
  mapping turns into pads: the same detection and mapping path as the live loop;
* ``replay:FILE``: contact episodes from a recorded e-skin session, in order.

:func:`deliver` plays a plan on a clock through the driver's pad-state API and
reports what the driver actually wrote (coalesced states never reach the
device and are not counted as delivered).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol as TypingProtocol

import numpy as np

from psychotact.errors import DeviceError, InputError
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.protocol import StimClass
from psychotact.session.plan import PadChange, StimulusPlan, merge_close, pads_plan, restrict

SOURCE_NAMES = ("sim-hand", "pads", "live", "replay:FILE")
LEAD_IN_S = 0.2  # quiet time before a scripted contact
TAIL_S = 0.3  # listening after the last transient


class Clock(TypingProtocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class PlanSource(TypingProtocol):
    name: str

    def plan(self, stim_class: StimClass) -> StimulusPlan: ...


class PadsSource:
    name = "pads"

    def __init__(self, mapping: PadMapping) -> None:
        self.mapping = mapping

    def plan(self, stim_class: StimClass) -> StimulusPlan:
        return pads_plan(stim_class, self.mapping)


def _contacts_to_plan(
    class_id: str, events: np.ndarray, t0_sample: int, rate: float, mapping: PadMapping,
    end_s: float, already: set[int],
) -> StimulusPlan:
    """Detector events (absolute samples, 1-based sensors) -> sensor and pad timelines."""
    touched = set(already)
    sensor_track: list[tuple[float, frozenset[int]]] = []
    for e in events:
        sensor, on = int(e["sensor"]), bool(e["contact"])
        if on:
            touched.add(sensor)
        else:
            touched.discard(sensor)
        t = (int(e["sample"]) - t0_sample) / rate
        if sensor_track and abs(sensor_track[-1][0] - t) < 1e-12:
            sensor_track[-1] = (t, frozenset(touched))
        else:
            sensor_track.append((t, frozenset(touched)))
    sensor_track.append((end_s, frozenset()))
    changes = [PadChange(t, mapping.pads_for(s)) for t, s in sensor_track]
    return StimulusPlan(class_id, merge_close(changes), tuple(sensor_track))


class SimHandSource:
    """The simulated hand, through the chapter-5 detector and the subject's mapping."""

    name = "sim-hand"

    def __init__(self, mapping: PadMapping, seed: int = 0) -> None:
        from psychotact.eskin.detector import ContactDetector
        from psychotact.eskin.simulator import SimulatedHand

        self.mapping = mapping
        self.hand = SimulatedHand(seed=seed)
        self.detector = ContactDetector()
        s = self.detector.settings
        self.rate = float(s.sample_rate_hz)
        # "Hands off" while the detector takes its offset and baseline.
        self.detector.process(self.hand.read_volts(s.init_samples + s.baseline_samples))

    def plan(self, stim_class: StimClass) -> StimulusPlan:
        hand, det = self.hand, self.detector
        t0_sample = hand.sample
        already = {i + 1 for i in np.flatnonzero(det.contact)}
        start = hand.time_s + LEAD_IN_S
        hand.schedule(stim_class.contact, start, label=stim_class.id)
        end = hand.idle_after_s + TAIL_S
        block = int(self.rate // 20)
        events = []
        while hand.time_s < end:
            n = min(block, max(1, round((end - hand.time_s) * self.rate)))
            res = det.process(hand.read_volts(n))
            if len(res.events):
                events.append(res.events)
        ev = np.concatenate(events) if events else np.empty(0, dtype=[("sample", "<i8"), ("sensor", "u1"), ("contact", "?")])
        return _contacts_to_plan(
            stim_class.id, ev, t0_sample, self.rate, self.mapping, (hand.sample - t0_sample) / self.rate, already
        )


def make_source(name: str, mapping: PadMapping, seed: int = 0) -> PlanSource:
    if name == "pads":
        return PadsSource(mapping)
    if name == "sim-hand":
        return SimHandSource(mapping, seed=seed)
    if name.startswith("replay:"):
        from psychotact.session.replay import ReplaySource

        return ReplaySource(name.removeprefix("replay:"), mapping)
    if name == "live":
        raise InputError("the live e-skin source needs the app's e-skin loop; run the session "
                         "from the app, or use --source sim-hand|pads|replay:FILE headless")
    raise InputError(f"unknown stimulus source {name!r} (sources are {', '.join(SOURCE_NAMES)})")


# --- delivery --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Delivery:
    onset: float  # session clock
    offset: float
    changes: tuple[PadChange, ...]  # what the driver wrote, t from onset
    expected: frozenset[int]
    stopped: str | None = None  # why delivery was cut short, if it was

    @property
    def pads(self) -> frozenset[int]:
        return frozenset().union(*(c.pads for c in self.changes)) if self.changes else frozenset()

    @property
    def missing(self) -> frozenset[int]:
        return self.expected - self.pads


class PadDriver(TypingProtocol):
    on_state_written: Callable[[int, float], None] | None

    def set_active(self, pads: Mapping[int, float], width_us: int | None = None) -> int: ...

    def all_off(self) -> int: ...

    def wait_idle(self, timeout_s: float = 5.0) -> bool: ...


class Deliverer:
    """Plays plans through a driver and records which states it actually wrote."""

    def __init__(self, driver: PadDriver, amplitudes: Mapping[int, float], clock: Clock,
                 width_us: int | None = None) -> None:
        self.driver = driver
        self.amplitudes = dict(amplitudes)
        self.clock = clock
        self.width_us = width_us
        self._lock = threading.Lock()
        self._sent: dict[int, frozenset[int]] = {}
        self._written: list[tuple[int, float]] = []
        self._chained = driver.on_state_written
        driver.on_state_written = self._on_written

    def _on_written(self, seq: int, t: float) -> None:
        with self._lock:
            self._written.append((seq, t))
        if self._chained is not None:
            self._chained(seq, t)

    @property
    def drivable(self) -> frozenset[int]:
        return frozenset(self.amplitudes)

    def deliver(self, plan: StimulusPlan, expected: frozenset[int],
                cancelled: Callable[[], bool] = lambda: False) -> Delivery:
        """Play ``plan`` (pads without an amplitude left out); stop early if ``cancelled()``."""
        playable = restrict(plan, self.drivable)
        with self._lock:
            self._sent.clear()
            self._written.clear()
        onset = self.clock.now()
        stopped: str | None = None
        try:
            for change in playable.changes:
                wait = onset + change.t - self.clock.now()
                if wait > 0:
                    self.clock.sleep(wait)
                if cancelled():
                    stopped = "cancelled"
                    break
                drives = {p: self.amplitudes[p] for p in change.pads}
                seq = self.driver.set_active(drives, self.width_us)
                with self._lock:
                    self._sent[seq] = change.pads
        except (DeviceError, InputError) as e:  # a stop, a lost link, a refused state
            stopped = str(e) or type(e).__name__
        if stopped:
            self._safe_off()
        self.driver.wait_idle(timeout_s=2.0)
        offset = self.clock.now()
        with self._lock:
            written = [(self._sent[s], t) for s, t in self._written if s in self._sent]
        changes = tuple(PadChange(max(0.0, t - onset), pads) for pads, t in written)
        return Delivery(onset, offset, changes, expected, stopped)

    def _safe_off(self) -> None:
        try:
            self.driver.all_off()
        except Exception:  # the driver is already stopped or gone: nothing more to send
            return
