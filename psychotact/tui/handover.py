"""What a worker thread opened, held for the screen that asked for it.

A worker posts a Message to say it is done, but a Message to a screen that has
gone is dropped: what it opened (a stimulator lease, a session's devices) would
stay open, and an emergency stop before the Message arrives would not know of
it. The worker puts what it opened here first; the screen's stop and exit find
it here, whichever thread gets there first, and what is put after the screen
has gone is closed at once: nothing stays open for a screen that is gone.

A lease is closed by giving it back on the app's releases' thread (:func:`given_back`):
its wait for the box ("all off" acknowledged) never holds the UI thread, so the
emergency key (F12) acts at once while a screen that left gives the stimulator back.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Generic, TypeVar

if TYPE_CHECKING:
    from psychotact.stim.lease import StimulatorLease
    from psychotact.stim.shared import SharedStimulator

T = TypeVar("T")


def given_back(shared: SharedStimulator, what: str) -> Callable[[StimulatorLease], None]:
    """How a screen's holder closes a lease: released on ``shared``'s releases' thread,
    after the ones before (its pads asked off at once); ``what``: the screen, for the log."""

    def give_back(lease: StimulatorLease) -> None:
        lease.lower_caps_now()  # the screen under it may stimulate before the release ends
        shared.give_back(lease.stim, lease.release, what)

    return give_back


class Handover(Generic[T]):
    def __init__(self, close: Callable[[T], None]) -> None:
        """``close``: how what is put is closed (a lease released, devices closed)."""
        self._close = close
        self._lock = threading.Lock()
        self._item: T | None = None
        self._closed = False

    def put(self, item: T) -> bool:
        """From the worker: keep ``item``; False when the screen has gone (closed here)."""
        with self._lock:
            if not self._closed:
                self._item = item
                return True
        self._close(item)
        return False

    def get(self) -> T | None:
        with self._lock:
            return self._item

    def close(self) -> bool:
        """The screen goes: what was put is closed, and whatever is put later at once.
        True if something was put (and is closed now)."""
        with self._lock:
            self._closed = True
            item, self._item = self._item, None
        if item is None:
            return False
        self._close(item)
        return True
