"""How well detected contacts match a script: hit rate, false contacts per minute, timing.

A scripted touch is **hit** when its sensor's contact switches on within
``tolerance_s`` of the touch's pressure ramp (onset to onset + rise) and
switches off again within ``tolerance_s`` of its release ramp. Every
switch-on that matches no scripted touch is a **false contact**.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from psychotact.eskin.simulator import SensorTouch


@dataclass(frozen=True)
class Score:
    touches: int
    hits: int
    onsets_found: int
    false_contacts: int
    minutes: float
    onset_delay_ms: tuple[float, ...]  # detection time - touch onset, for each found onset

    @property
    def hit_rate(self) -> float:
        return self.hits / self.touches if self.touches else 1.0

    @property
    def false_per_minute(self) -> float:
        return self.false_contacts / self.minutes if self.minutes else 0.0

    def summary(self) -> str:
        delay = np.median(self.onset_delay_ms) if self.onset_delay_ms else float("nan")
        return (
            f"hit rate {100 * self.hit_rate:.1f} % ({self.hits}/{self.touches}), "
            f"onsets {self.onsets_found}/{self.touches}, "
            f"false contacts {self.false_per_minute:.2f}/min ({self.false_contacts} in "
            f"{self.minutes:.1f} min), median onset delay {delay:.0f} ms"
        )


def score(
    touches: Iterable[SensorTouch],
    events: np.ndarray,
    rate_hz: float,
    duration_s: float,
    tolerance_s: float = 0.15,
) -> Score:
    """Match detector events (EVENT_DTYPE, samples from the recording start) to touches."""
    by_sensor: dict[int, list[tuple[float, bool]]] = {}
    for e in events:
        by_sensor.setdefault(int(e["sensor"]), []).append(
            (float(e["sample"]) / rate_hz, bool(e["contact"]))
        )
    used: set[tuple[int, float]] = set()
    touch_list = list(touches)
    hits = onsets = 0
    delays: list[float] = []
    for t in touch_list:
        evs = by_sensor.get(t.sensor, [])
        on = next(
            (
                tt
                for tt, v in evs
                if v
                and (t.sensor, tt) not in used
                and t.onset_s - tolerance_s <= tt <= t.onset_s + t.rise_s + tolerance_s
            ),
            None,
        )
        if on is None:
            continue
        used.add((t.sensor, on))
        onsets += 1
        delays.append(1000.0 * (on - t.onset_s))
        off = next(
            (
                tt
                for tt, v in evs
                if not v and t.release_s - tolerance_s <= tt <= t.release_s + t.rise_s + tolerance_s
            ),
            None,
        )
        if off is not None:
            hits += 1
    false = sum(1 for s, evs in by_sensor.items() for tt, v in evs if v and (s, tt) not in used)
    return Score(len(touch_list), hits, onsets, false, duration_s / 60.0, tuple(delays))
