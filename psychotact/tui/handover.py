"""What a worker thread opened, held for the screen that asked for it.

A worker posts a Message to say it is done, but a Message to a screen that has
gone is dropped: the stimulator it opened would stay open, and an emergency
stop before the Message arrives would not know of it. The worker puts what it
opened here first; the screen's stop and exit take it from here, whichever
thread gets there first.
"""

from __future__ import annotations

import threading
from typing import Generic, TypeVar

T = TypeVar("T")


class Handover(Generic[T]):
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._item: T | None = None
        self._closed = False

    def put(self, item: T) -> bool:
        """From the worker: False when the screen has gone (nothing kept; close it yourself)."""
        with self._lock:
            if self._closed:
                return False
            self._item = item
            return True

    def get(self) -> T | None:
        with self._lock:
            return self._item

    def close(self) -> T | None:
        """The screen goes: what was put (the caller closes it); later puts are refused."""
        with self._lock:
            self._closed = True
            item, self._item = self._item, None
            return item
