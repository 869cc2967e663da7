"""A slow disk never holds the session screen's UI thread, and a stimulus still waits for it.

The screen wrote the trial log's row (and its fsync), the journal and the sidecar in its
key and Message handlers: an fsync that took its time held every key behind it, F12 too,
and the heartbeat (issue 25). Here the trial log's fsync is held until the test lets it
go (a disk as slow as we like, without a slow machine): F12 must act meanwhile, and the
next stimulus must not start before the row is on disk.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from textual import events
from textual.pilot import Pilot

from psychotact.files import durable
from psychotact.session.log import read_rows
from psychotact.session.runner import Stage
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import held_up, not_held_up, present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text
from tests.waiting import TIMEOUT_S, until, wait_for


class SlowDisk:
    """``durable``'s os, whose fsync of a file named ``*suffix`` (the trial log by
    default) waits while ``held`` (once armed).

    While it waits, ``meanwhile()`` runs on the waiting thread (what the test does then),
    and ``entered_on`` says which thread that was."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, suffix: str = "_beh.tsv") -> None:
        self.armed = False
        self.entered = threading.Event()
        self.release = threading.Event()
        self.entered_on: str | None = None
        self.meanwhile = lambda: None
        real: ModuleType = os

        slow = self

        class Os:
            def __getattr__(self, name: str) -> Any:
                return getattr(real, name)

            def fsync(self, fd: int) -> None:
                if slow.armed and real.readlink(f"/proc/self/fd/{fd}").endswith(suffix):
                    slow.armed = False
                    slow.entered_on = threading.current_thread().name
                    slow.entered.set()
                    slow.meanwhile()
                    slow.release.wait(TIMEOUT_S)
                real.fsync(fd)

        monkeypatch.setattr(durable, "os", Os())


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("S1")


async def _answered_once_then_slow(pilot: Any, app: PsychotactApp, disk: SlowDisk) -> SessionScreen:
    screen = app.screen
    assert isinstance(screen, SessionScreen)
    assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
    await pilot.press("enter")  # the introduction is over
    await present_until_answerable(pilot, screen, press=Pilot.press)
    disk.armed = True  # the answer's row waits for the disk
    return screen


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds through /proc")
async def test_f12_acts_while_the_trial_log_waits_for_the_disk(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    disk = SlowDisk(monkeypatch)
    app = session_app(subject, 1.0)
    stopped_while_held: list[bool] = []
    async with app.run_test(size=(160, 50)) as pilot:
        screen = await _answered_once_then_slow(pilot, app, disk)
        stim = screen.stim

        def press_f12_and_see() -> None:  # on the thread that waits for the disk
            app.post_message(events.Key("f12", None))
            stopped_while_held.append(wait_for(lambda: stim.state.stopped, 10.0))

        disk.meanwhile = press_f12_and_see
        try:
            await pilot.press("2")  # the answer: its row goes to the (slow) trial log
            assert await until(pilot, disk.entered.is_set)
            assert await until(pilot, lambda: bool(stopped_while_held))
        finally:
            disk.release.set()
    assert disk.entered_on != "MainThread"  # not on the UI thread
    assert stopped_while_held == [True], "F12 waited for the trial log's fsync"


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds through /proc")
async def test_the_next_stimulus_waits_for_the_row_on_disk(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    disk = SlowDisk(monkeypatch)
    app = session_app(subject, 1.0)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = await _answered_once_then_slow(pilot, app, disk)
        box = screen.stim.simulator
        assert box is not None
        held = len(screen.runner.rows)  # trials a loaded machine held up: presented again
        try:
            await pilot.press("2")
            assert await until(pilot, disk.entered.is_set)
            await pilot.press("space")  # the next stimulus, while the row waits for the disk
            assert await until(pilot, lambda: screen.runner.stage == Stage.DELIVERING)
            assert await until(pilot, waiting_for_the_disk)  # its worker waits there
            assert box.stimulating() == {} and not screen.stim.state.active
        finally:
            disk.release.set()
        assert await until(pilot, lambda: bool(box.timeline) and bool(box.timeline[-1].pads))
        runner = screen.runner
        # the subject's turn, or (a loaded machine held the next trial up) its row
        assert await until(
            pilot, lambda: runner.stage == Stage.RESPONDING or len(runner.rows) > held + 1
        )
        assert all(held_up(r) for r in runner.rows[held + 1 :]), runner.rows[-1].invalid_reason
    (row,) = not_held_up(read_rows(screen.prepared.paths.tsv)[0])  # before the next trial
    assert row.trial == 1 + held and row.response_key == "2"


def waiting_for_the_disk() -> bool:
    """A thread of this process waits in WriteQueue.written (the delivery's worker)."""
    import sys

    for frame in sys._current_frames().values():
        f: Any = frame
        while f is not None:
            if f.f_code.co_name == "written" and "write_queue" in f.f_code.co_filename:
                return True
            f = f.f_back
    return False


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names fds through /proc")
async def test_the_ui_loop_runs_while_the_session_is_prepared_on_a_slow_disk(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Preparing a session creates its files and fsyncs them (100-400 ms at load 15, on
    the UI thread at every session's start, the heartbeat's and F12's loop held)."""
    disk = SlowDisk(monkeypatch)
    disk.armed = True  # the new trial log's fsync waits for the disk
    app = session_app(subject, 1.0)
    loop_ran: list[bool] = []

    def see_the_loop_run() -> None:  # on the thread that waits for the disk
        ran = threading.Event()
        threading.Thread(target=app.call_from_thread, args=(ran.set,), daemon=True).start()
        loop_ran.append(ran.wait(10.0))

    disk.meanwhile = see_the_loop_run
    async with app.run_test(size=(160, 50)) as pilot:
        try:
            assert await until(pilot, disk.entered.is_set)
            assert await until(pilot, lambda: bool(loop_ran))
        finally:
            disk.release.set()
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
    assert disk.entered_on != "MainThread"
    assert loop_ran == [True], "the UI loop waited for the session's files"
