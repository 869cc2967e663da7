"""Waiting for something that happens on another thread or a later frame (never a fixed sleep).

The timeouts are only a bound for a test that is going to fail: a passing wait returns as
soon as its condition holds, so they are generous enough for a loaded 2-core machine.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from textual import events
from textual.message_pump import MessagePump
from textual.pilot import Pilot

TIMEOUT_S = 30.0
# A fresh ``python -m psychotact ...`` printing its first line (a simulated box's address):
# its imports alone took over 30 s on a loaded machine (4 CPU burners and a suite's four
# workers: "the simulated stimulator printed no address").
PROCESS_START_S = 120.0


def wait_for(pred: Callable[[], bool], timeout: float = TIMEOUT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


async def until(pilot: Pilot, pred: Callable[[], bool], timeout: float = TIMEOUT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        await pilot.pause(0.02)
    return pred()


async def press_now(pilot: Pilot, key: str) -> None:
    """A key as the terminal delivers it, then back to the test at once.

    ``Pilot.press`` afterwards waits for the process to go idle (Textual's
    ``wait_for_idle``: CPU time against wall time, up to 1 s, twice). A screen with a
    reader thread running (the live view's e-skin) never goes idle, so ``press``
    returns some 2 s late, after a 1.1 s touch is already over. Wait on what the key
    should cause instead, with ``until``.
    """
    pilot.app.post_message(events.Key(key, key if len(key) == 1 else None))
    await pilot.pause(0)


async def workers_ended(pilot: Pilot, timeout: float = TIMEOUT_S) -> bool:
    """Every worker of the app has ended (done, failed, or cancelled by a newer one of its
    group) and what the last ones posted was handled without starting another.

    Not ``App.workers.wait_for_complete``: it raises ``WorkerCancelled`` when an exclusive
    worker is replaced meanwhile, as the results screen's analysis is when its lists fill
    in (on a loaded machine the first analysis was still running then).
    """

    def ended() -> bool:
        return all(w.is_finished for w in pilot.app.workers)

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        await pilot.pause()
        if ended():
            await pilot.pause()  # what the last one posted is handled: it may start another
            if ended():
                return True
        else:
            await pilot.pause(0.02)
    return False


async def handled(pilot: Pilot, timeout: float = TIMEOUT_S) -> bool:
    """Every key pressed so far has been handled, wherever it went: a marker follows the
    keys' own way (the app, the focused widget or the screen, each of its ancestors up
    to the app, where the bindings run) and arrives after them at every step.

    Then "the key did nothing" can be asserted: a fixed pause only hopes the key was
    handled by then (and asserting what it should show after one fails under load).
    """
    app = pilot.app
    done = asyncio.Event()

    def hop(path: list[MessagePump]) -> None:
        if not path:
            done.set()
        elif not path[0].call_later(hop, path[1:]):
            hop(path[1:])  # that node has gone: the key cannot wait there either

    def start() -> None:
        target = app.focused or app.screen
        hop([target, *target.ancestors])

    app.call_later(start)
    try:
        await asyncio.wait_for(done.wait(), timeout)
    except TimeoutError:
        return False
    await pilot.pause(0)
    return True
