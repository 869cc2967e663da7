"""Waiting for something that happens on another thread or a later frame (never a fixed sleep)."""

from __future__ import annotations

import time
from collections.abc import Callable

from textual.pilot import Pilot


def wait_for(pred: Callable[[], bool], timeout: float = 8.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


async def until(pilot: Pilot, pred: Callable[[], bool], timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        await pilot.pause(0.02)
    return pred()
