"""What one presentation drives: a timeline of pad sets (pure).

A plan lists pad-set changes in seconds from the presentation's start; the
last change turns everything off. The ``pads`` source builds plans straight
from the protocol file (a class's ``pads`` list, or the pads its contact's
sensors drive under the subject's mapping); the other sources (simulated hand,
replay) produce plans from detected contacts. The same functions measure what
was actually delivered, so the log and the simulated observer see it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from psychotact.eskin.simulator import contact_sensors
from psychotact.model.mapping import Mapping
from psychotact.model.protocol import StimClass

# Changes closer together than this merge: the link carries ~10-20 updates/s.
MIN_UPDATE_S = 0.02


@dataclass(frozen=True)
class PadChange:
    t: float
    pads: frozenset[int]
    # (pad, mA, µs) per pad when the feedback coding sets them; () = each pad's working
    # amplitude at the protocol's width
    levels: tuple[tuple[int, float, int], ...] = ()

    @property
    def state(self) -> tuple[frozenset[int], tuple[tuple[int, float, int], ...]]:
        return self.pads, self.levels

    def only(self, allowed: frozenset[int]) -> PadChange:
        return PadChange(
            self.t, self.pads & allowed, tuple(v for v in self.levels if v[0] in allowed)
        )


@dataclass(frozen=True)
class StimulusPlan:
    class_id: str
    changes: tuple[PadChange, ...]
    # sensor-set changes on the same clock, for the familiarization view (may be empty)
    sensors: tuple[tuple[float, frozenset[int]], ...] = ()
    # the e-skin's samples (n x 64 volts, 2000 Hz) from t = 0, when the source has them
    eskin: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def duration(self) -> float:
        return self.changes[-1].t if self.changes else 0.0

    @property
    def pads(self) -> frozenset[int]:
        return frozenset().union(*(c.pads for c in self.changes)) if self.changes else frozenset()

    def sensors_at(self, t: float) -> frozenset[int]:
        on: frozenset[int] = frozenset()
        for when, sensors in self.sensors:
            if when > t:
                break
            on = sensors
        return on


@dataclass(frozen=True)
class Shown:
    """A plan being played, and when it began (session clock)."""

    plan: StimulusPlan
    onset: float

    def sensors_at(self, now: float) -> frozenset[int]:
        return self.plan.sensors_at(now - self.onset)


def expected_pads(stim_class: StimClass, mapping: Mapping) -> frozenset[int]:
    """The pads a class should drive: its own pad list, or its contact's sensors mapped."""
    if stim_class.pads:
        return frozenset(stim_class.pads)
    return mapping.pads_for(contact_sensors(stim_class.contact))


def merge_close(
    changes: Iterable[PadChange], min_gap_s: float = MIN_UPDATE_S
) -> tuple[PadChange, ...]:
    """Drop repeated states; a state less than ``min_gap_s`` after the last one replaces it."""
    out: list[PadChange] = []
    for c in sorted(changes, key=lambda c: c.t):
        if out and c.t - out[-1].t < min_gap_s:
            out[-1] = PadChange(out[-1].t, c.pads, c.levels)
            if len(out) >= 2 and out[-1].state == out[-2].state:
                out.pop()
            continue
        if out and c.state == out[-1].state:
            continue
        out.append(c)
    if out and out[-1].pads:
        out.append(PadChange(out[-1].t + min_gap_s, frozenset()))
    return tuple(out)


def pads_plan(stim_class: StimClass, mapping: Mapping) -> StimulusPlan:
    """The ``pads`` source: onsets spread evenly over ``spread_s``, held, then all off."""
    contact = stim_class.contact
    if stim_class.pads:
        pads: Sequence[int] = stim_class.pads
        sensors: Sequence[int] = ()
    else:
        sensors = contact_sensors(contact)
        reached: dict[int, int] = {}  # pad -> the first of the contact's sensors driving it
        for rank, s in enumerate(sensors):
            for p in mapping.pads_of(s):
                reached.setdefault(p, rank)
        pads = sorted(mapping.pads_for(sensors), key=reached.__getitem__)
    n = len(pads)
    changes: list[PadChange] = []
    on: set[int] = set()
    for k, pad in enumerate(pads):
        on.add(pad)
        t = contact.spread_s * k / (n - 1) if n > 1 else 0.0
        changes.append(PadChange(t, frozenset(on)))
    end = contact.spread_s + contact.hold_s
    changes.append(PadChange(end, frozenset()))
    sensor_track: list[tuple[float, frozenset[int]]] = []
    if sensors:
        touched: set[int] = set()
        for k, s in enumerate(sensors):
            touched.add(s)
            t = contact.spread_s * k / (len(sensors) - 1) if len(sensors) > 1 else 0.0
            sensor_track.append((t, frozenset(touched)))
        sensor_track.append((end, frozenset()))
    return StimulusPlan(stim_class.id, merge_close(changes), tuple(sensor_track))


def restrict(plan: StimulusPlan, drivable: frozenset[int] | set[int]) -> StimulusPlan:
    """The plan with pads that may not be driven (no working amplitude) left out."""
    allowed = frozenset(drivable)
    kept = merge_close(c.only(allowed) for c in plan.changes)
    return StimulusPlan(plan.class_id, kept, plan.sensors)


def pad_ranges(pads: Iterable[int]) -> str:
    """1 2 3 7 9 10 -> "1-3, 7, 9-10": pads in words."""
    out: list[list[int]] = []
    for pad in sorted(set(pads)):
        if out and pad == out[-1][-1] + 1:
            out[-1].append(pad)
        else:
            out.append([pad])
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in out)


def pad_list(pads: Iterable[int]) -> str:
    ids = sorted(pads)
    return ",".join(map(str, ids)) if ids else "n/a"


@dataclass(frozen=True)
class Signal:
    """A planned source's e-skin signal of one presentation (times from its start)."""

    volts: np.ndarray  # (samples, channels)
    events: np.ndarray  # EVENT_DTYPE, samples from the presentation's start
    rate_hz: float


def on_span(changes: Sequence[PadChange]) -> float:
    """How long a timeline stimulates: its first state with pads to the all-off after its
    last one (to its last change if it never goes off)."""
    on = [i for i, c in enumerate(changes) if c.pads]
    if not on:
        return 0.0
    end = changes[on[-1] + 1].t if on[-1] + 1 < len(changes) else changes[on[-1]].t
    return end - changes[on[0]].t


ON_TIME_TOLERANCE_S = 0.25  # real seconds the box's on-time may differ from the plan's


@dataclass(frozen=True)
class Delivery:
    """One presentation as the stimulator acknowledged it (built by
    :func:`psychotact.session.settle.acknowledged`, from the driver's acknowledgement log).

    ``onset``/``offset``: when the box acknowledged its first stimulating state and the
    all-off after its last one (the window's start and end when it acknowledged none);
    ``changes``: the acknowledged states, ``t`` from ``onset``, with each pad's level. The
    rest is what the player knew: the window, what it planned, whether it sent anything."""

    onset: float  # session clock
    offset: float
    changes: tuple[PadChange, ...]  # what the box acknowledged running, t from onset
    expected: frozenset[int]
    start: float  # the window (session clock): before its first command
    end: float  # and once its replies were in (or it stopped)
    stopped: str | None = None  # why delivery was cut short, if it was
    planned: frozenset[int] = frozenset()  # the pads it meant to drive (none: nothing to do)
    known: bool = True  # False: for a while what the box ran was not known
    sent: bool = False  # a stimulating state was written to the stimulator
    ended: bool = True  # the box acknowledged all off after its last stimulating state
    on_s: float = 0.0  # acknowledged on-time (on_span of changes)
    planned_on_s: float | None = None  # the plan's on-time as played (None: not planned)
    # From asking the first stimulating state to its acknowledgement: the acknowledged
    # on-time is the planned one less this (the link's onset latency), within tolerance.
    onset_lag_s: float = 0.0
    suspended_s: float = 0.0  # the computer was suspended this long during the window
    tolerance_s: float = ON_TIME_TOLERANCE_S  # on-time tolerance, in session seconds
    # The live loop: how far behind the e-skin's frames its reader ran at worst (real
    # seconds); past ON_TIME_TOLERANCE_S the pads followed the touch late (held up).
    lag_s: float = 0.0

    @property
    def pads(self) -> frozenset[int]:
        """Every pad the stimulator acknowledged running during the presentation."""
        return frozenset().union(*(c.pads for c in self.changes)) if self.changes else frozenset()

    @property
    def missing(self) -> frozenset[int]:
        return self.expected - self.pads
