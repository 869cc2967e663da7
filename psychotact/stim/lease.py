"""A stimulator lease: the one way a screen or a session takes a driver, and gives it back.

The lender (the app's :class:`~psychotact.stim.shared.SharedStimulator`) is passed in,
or there is none. With a lender the lease waits for its connection, puts the
subject's caps and anodes on the driver, and on release gives back what it found;
without one it opens its own driver with those caps and anodes and closes it on
release. Either way stimulation is off when the lease ends, on every path (the body
raised, an emergency stop, a lost link): only what the lease opened is closed, and the
caps it gives back are never above the ones it found.
"""

from __future__ import annotations

import contextlib
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Protocol

from psychotact.errors import DeviceError, PsychotactError
from psychotact.stim.safety import Caps

if TYPE_CHECKING:
    from psychotact.stim.driver import Stimulator
    from psychotact.stim.profile import DeviceProfile

WAIT_S = 15.0  # longest a lease waits for the lender's connection
OFF_WAIT_S = 2.0  # longest the release waits for "all off" to be acknowledged


class Lender(Protocol):
    """What a lease needs of the app's shared connection."""

    url: str
    error: str | None

    def wait(self, timeout_s: float = ...) -> Stimulator | None: ...


@dataclass(frozen=True)
class Found:
    """What a borrowed driver had before the lease: what it gets back."""

    caps: Caps
    anodes: tuple[int, ...]


def applied_caps(found: Caps, wanted: Caps) -> Caps:
    """The caps a borrowed driver gets: the subject's, never a global cap above the found one."""
    return Caps(min(found.global_cap_ma, wanted.global_cap_ma), dict(wanted.pad_caps_ma))


def lowest_caps(a: Caps, b: Caps) -> Caps:
    """Caps under both: the lower global cap, and on every pad either caps the lower cap."""
    pads = set(a.pad_caps_ma) | set(b.pad_caps_ma)
    return Caps(
        min(a.global_cap_ma, b.global_cap_ma),
        {p: min(a.pad_caps_ma.get(p, math.inf), b.pad_caps_ma.get(p, math.inf)) for p in pads},
    )


def restored_caps(found: Caps, applied: Caps, now: Caps) -> Caps:
    """The caps a borrowed driver gets back: the found ones; a global cap lowered during the
    lease by someone else (the settings screen) stays lowered, never raised to the found."""
    global_ma = found.global_cap_ma
    if now.global_cap_ma < applied.global_cap_ma:
        global_ma = min(global_ma, now.global_cap_ma)
    return Caps(global_ma, dict(found.pad_caps_ma))


@dataclass
class StimulatorLease:
    """A driver held for one user; :meth:`release` (or leaving ``with``) gives it back."""

    stim: Stimulator
    found: Found | None  # None: the lease opened the driver (and closes it)
    applied: Caps | None = None  # the caps last put on a borrowed driver
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _released: bool = field(default=False, repr=False)

    @property
    def owned(self) -> bool:
        return self.found is None

    def set_caps(self, caps: Caps) -> None:
        """New caps for the holder (a discomfort lowers a pad's), under the same rule."""
        if self.found is not None:
            caps = applied_caps(self.found.caps, caps)
            self.applied = caps
        self.stim.set_caps(caps)

    def lower_caps_now(self) -> None:
        """A borrowed driver's caps down to the lower of the found and the current ones, at
        once: while the release still waits for the box, whoever holds the driver next (the
        screen under the one that left) stays under its own caps and under these. The
        release gives back the found ones. Never raises a device error."""
        if self.found is None:
            return
        with contextlib.suppress(PsychotactError, OSError):
            self.stim.set_caps(lowest_caps(self.found.caps, self.stim.caps))

    def release(self) -> None:
        """Stimulation off; then an own driver is closed, a borrowed one gets back what it
        had. Safe to call more than once, from any thread; never raises a device error."""
        with self._lock:
            if self._released:
                return
            self._released = True
        try:
            stimulation_off(self.stim)
        finally:
            self._give_back()

    def _give_back(self) -> None:
        stim = self.stim
        if self.found is None:
            with contextlib.suppress(PsychotactError, OSError):
                stim.close()
            return
        caps = restored_caps(self.found.caps, self.applied or stim.caps, stim.caps)
        with contextlib.suppress(PsychotactError, OSError):
            stim.set_caps(caps)
        try:
            stim.set_anodes(self.found.anodes)
        except PsychotactError as e:  # a pad still on: the subject's anodes stay
            stim.event(f"lease: the anodes found could not be given back: {e}")

    def __enter__(self) -> StimulatorLease:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def stimulation_off(stim: Stimulator) -> None:
    """Every pad off and acknowledged; if that cannot be confirmed, the emergency stop."""
    try:
        stim.all_off()
        if stim.wait_idle(OFF_WAIT_S) and not stim.state.active:
            return
    except Exception as e:  # whatever failed, the stop below still runs
        with contextlib.suppress(Exception):
            stim.note_error(f"lease: all off failed: {e!r}")
    with contextlib.suppress(Exception):
        stim.emergency_stop("lease ended: all off not confirmed", wait=True)


def lease_stimulator(
    lender: Lender | None,
    caps: Caps,
    anodes: tuple[int, ...],
    *,
    url: str,
    profile: str | Path | DeviceProfile,
    wait_s: float = WAIT_S,
    **open_options: Any,
) -> StimulatorLease:
    """Borrow ``lender``'s driver (waited for) with these caps and anodes, or, with no
    lender, open one's own on ``url`` (``open_options`` go to ``open_stimulator``)."""
    if lender is None:
        from psychotact.stim.driver import open_stimulator

        stim = open_stimulator(url, profile, caps, anodes=anodes, **open_options)
        return StimulatorLease(stim, found=None)
    stim_or_none = lender.wait(wait_s)
    if stim_or_none is None:
        raise DeviceError(lender.error or "the stimulator did not connect")
    return borrow(stim_or_none, caps, anodes)


def borrow(stim: Stimulator, caps: Caps, anodes: tuple[int, ...]) -> StimulatorLease:
    """A lease on a driver someone else opened (and closes)."""
    found = Found(stim.caps, stim.anodes)
    applied = applied_caps(found.caps, caps)
    stim.set_caps(applied)
    try:
        stim.set_anodes(anodes)
    except BaseException:
        stim.set_caps(found.caps)
        raise
    return StimulatorLease(stim, found=found, applied=applied)
