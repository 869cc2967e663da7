"""Clocks the driver and the simulated link share, so time can run faster than real.

Every timing decision (pacing, reply timeouts, watchdog, pulse length, wire time on
the simulated link) goes through one clock. ``ScaledClock(speed=50)`` runs the whole
system fifty times faster than real time for soak runs.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...

    def real(self, seconds: float) -> float:
        """Real seconds that ``seconds`` of this clock take (for blocking waits)."""
        ...


class MonotonicClock:
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def real(self, seconds: float) -> float:
        return max(0.0, seconds)


class ScaledClock:
    """Clock time runs ``speed`` times faster than the monotonic clock."""

    def __init__(self, speed: float = 1.0, start: float = 0.0) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        self.speed = speed
        self._start = start
        self._t0 = time.perf_counter()

    def now(self) -> float:
        return self._start + (time.perf_counter() - self._t0) * self.speed

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds / self.speed)

    def real(self, seconds: float) -> float:
        return max(0.0, seconds / self.speed)


def wait_until(clock: Clock, cond: threading.Condition, deadline: float) -> bool:
    """Wait on ``cond`` (held by the caller) until notified or the clock passes ``deadline``."""
    remaining = deadline - clock.now()
    if remaining <= 0:
        return False
    return cond.wait(clock.real(remaining))
