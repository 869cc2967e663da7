"""The coding's inputs and outputs (pure)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

from psychotact.model.hand import N_SENSORS, Region, sensor
from psychotact.model.mapping import Mapping as PadMapping

EPS = 1e-9


@dataclass(frozen=True)
class SensorEvent:
    """One detector event: ``press`` (contact on) or release, at ``t`` s from the start.

    ``strength``: the transient's peak response over the sensor's threshold (>= 1 at a
    detection; 1.0 when unknown). ``onset``: when the sensor turned active for this
    transient (the event itself is taken at the transient's peak; None: unknown, = ``t``).
    """

    t: float
    sensor: int
    press: bool
    strength: float = 1.0
    onset: float | None = None

    @property
    def start(self) -> float:
        return self.t if self.onset is None else min(self.onset, self.t)


@dataclass(frozen=True)
class Drive:
    amp_ma: float
    width_us: int


@dataclass(frozen=True)
class Frame:
    """From ``t`` on, exactly these pads are driven (an empty frame: all off)."""

    t: float
    drives: Mapping[int, Drive]

    @property
    def pads(self) -> frozenset[int]:
        return frozenset(self.drives)


@dataclass(frozen=True)
class PadRange:
    """A pad's calibrated range and its hard ceiling (mA)."""

    threshold_ma: float
    working_ma: float
    cap_ma: float  # min(device limit, global cap, the pad's cap)


@dataclass(frozen=True)
class Grid:
    """The device grid (the stimulator profile's limits)."""

    amp_step_ma: float = 0.1
    amp_max_ma: float = 10.0
    width_min_us: int = 50
    width_max_us: int = 5000
    width_step_us: int = 10


@dataclass(frozen=True)
class Context:
    """What every scheme needs besides the events: the subject's mapping and pad ranges."""

    mapping: PadMapping
    ranges: Mapping[int, PadRange]  # pads that may be driven
    width_us: int = 100
    grid: Grid = field(default_factory=Grid)

    def ceiling(self, pad: int) -> float:
        r = self.ranges[pad]
        return min(r.cap_ma, self.grid.amp_max_ma)

    def floor_amp(self, amp_ma: float) -> float:
        step = self.grid.amp_step_ma
        return round(math.floor(amp_ma / step + 1e-6) * step, 6)

    def drive(self, pad: int, amp_ma: float, width_us: int | None = None) -> Drive | None:
        """The drive for ``pad`` on the grid, at or below its ceiling; None: not drivable."""
        if pad not in self.ranges:
            return None
        amp = self.floor_amp(max(0.0, min(amp_ma, self.ceiling(pad))))
        if amp <= EPS:
            return None
        g = self.grid
        w = self.width_us if width_us is None else width_us
        w = min(g.width_max_us, max(g.width_min_us, (int(w) // g.width_step_us) * g.width_step_us))
        return Drive(amp, w)

    @cached_property
    def _working(self) -> dict[int, Drive | None]:
        return {p: self.drive(p, r.working_ma) for p, r in self.ranges.items()}

    def working(self, pad: int) -> Drive | None:
        return self._working.get(pad)

    @cached_property
    def _sensor_pads(self) -> dict[int, frozenset[int]]:
        return {s: frozenset(self.mapping.pads_of(s)) for s in range(1, N_SENSORS + 1)}

    def pads_of(self, sensors: Iterable[int]) -> frozenset[int]:
        out: frozenset[int] = frozenset()
        for s in sensors:
            out = out | self._sensor_pads.get(s, frozenset())
        return out


def region_of_pad(mapping: PadMapping, pad: int) -> Region | None:
    sensors = mapping.sensors_of(pad)
    return sensor(min(sensors)).region if sensors else None


def contact_timeline(
    events: Sequence[SensorEvent],
) -> list[tuple[float, frozenset[int], dict[int, float]]]:
    """(t, sensors in contact, sensor -> its press strength) after each event time."""
    out: list[tuple[float, frozenset[int], dict[int, float]]] = []
    on: dict[int, float] = {}
    for e in sorted(events, key=lambda e: e.t):
        if e.press:
            on[e.sensor] = e.strength
        else:
            on.pop(e.sensor, None)
        state = (e.t, frozenset(on), dict(on))
        if out and abs(out[-1][0] - e.t) <= EPS:
            out[-1] = state
        else:
            out.append(state)
    return out


def simplify(frames: Sequence[Frame], end_s: float) -> tuple[Frame, ...]:
    """Sorted, repeated states dropped, ending all off no earlier than ``end_s``."""
    out: list[Frame] = []
    for f in sorted(frames, key=lambda f: f.t):
        if out and abs(out[-1].t - f.t) <= EPS:
            out[-1] = Frame(out[-1].t, f.drives)
            if len(out) >= 2 and out[-1].drives == out[-2].drives:
                out.pop()
            continue
        if out and f.drives == out[-1].drives:
            continue
        if not out and not f.drives:
            continue
        out.append(f)
    if out and out[-1].drives:
        out.append(Frame(max(end_s, out[-1].t), {}))
    return tuple(out)
