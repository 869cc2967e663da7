"""Clocks the driver and the simulated link share, so time can run faster than real.

Every timing decision (pacing, watchdog, pulse length, wire time on the simulated
link) goes through one clock. ``ScaledClock(speed=50)`` runs the whole system fifty
times faster than real time for soak runs (its outcome depends on how fast the machine
keeps up). ``VirtualClock`` is simulated time for an all-simulated set-up: it moves
only from one event to the next (a discrete-event clock), the driver's writer is
stepped on it (no free-running threads), so a run's outcome depends on its seed only,
never on its speed or the machine's load; ``speed`` only throttles it for watching.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...

    def advance_to(self, t: float) -> None:
        """Return at clock time ``t`` (at once if it has passed): a real clock sleeps until
        then; simulated time moves there, running nothing meanwhile (the wire's time)."""
        ...

    def real(self, seconds: float) -> float:
        """Real seconds that ``seconds`` of this clock take (for blocking waits)."""
        ...


class MonotonicClock:
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def advance_to(self, t: float) -> None:
        self.sleep(t - self.now())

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

    def advance_to(self, t: float) -> None:
        self.sleep(t - self.now())

    def real(self, seconds: float) -> float:
        return max(0.0, seconds / self.speed)


class VirtualClock:
    """Simulated time (discrete events): it moves only when something advances it.

    ``sleep(s)`` first lets every attached pump (the driver's stepped writer) do what is
    due by then, in time order, then moves to ``now + s``; ``advance_to(t)`` only moves
    (the simulated wire, the box's replies). ``speed``: at most that many times real
    time (for watching); ``0``: as fast as the machine goes. The speed never changes what
    happens, only how long it takes. ``real(s)`` is ``s``: waits are sized in simulated
    seconds, and nothing on this clock blocks on them.
    """

    def __init__(self, start: float = 0.0, speed: float = 0.0) -> None:
        if speed < 0:
            raise ValueError("speed must be 0 (unthrottled) or positive")
        self.speed = speed
        self._now = start
        self._v0 = start
        self._r0 = time.perf_counter()
        self._pumps: list[Callable[[float], None]] = []
        self._pumping = False

    def now(self) -> float:
        return self._now

    def advance_to(self, t: float) -> None:
        if t <= self._now:
            return
        self._now = t
        if self.speed > 0:
            ahead = (t - self._v0) / self.speed - (time.perf_counter() - self._r0)
            if ahead > 0:
                time.sleep(ahead)

    def sleep(self, seconds: float) -> None:
        target = self._now + max(0.0, seconds)
        if not self._pumping:  # a pump that sleeps (pacing) only moves time
            self._pumping = True
            try:
                for pump in list(self._pumps):
                    pump(target)
            finally:
                self._pumping = False
        self.advance_to(target)

    def real(self, seconds: float) -> float:
        return max(0.0, seconds)

    def attach(self, pump: Callable[[float], None]) -> None:
        """``pump(until)`` runs on every sleep: do what is due by clock time ``until``."""
        self._pumps.append(pump)

    def detach(self, pump: Callable[[float], None]) -> None:
        if pump in self._pumps:
            self._pumps.remove(pump)
