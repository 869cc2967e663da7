"""Escape aborts the session screen: a stimulus that went out keeps its row (valid=0, interrupted=1)."""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.pilot import Pilot

from psychotact.config import load_settings
from psychotact.session.journal import read_journal
from psychotact.session.log import read_rows
from psychotact.session.runner import Stage
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import not_held_up, present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text, written
from tests.waiting import handled, press_now, until

_text = shown_text


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("P2")


def _app(subject: str, speed: float) -> PsychotactApp:
    return session_app(subject, speed, reps=1)


@pytest.mark.parametrize("when", ["during the stimulus", "before an answer"])
async def test_escape_after_the_stimulus_went_out_keeps_its_row(subject: str, when: str) -> None:
    # In real time the stimulus lasts about a second: long enough to abort inside it.
    app = _app(subject, speed=1.0 if when == "during the stimulus" else 10.0)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        if when == "during the stimulus":
            await press_now(pilot, "space")  # press() may wait out the stimulus (idle waits)
            assert await until(pilot, lambda: bool(screen.stim.state.active)), _text(screen)
            assert screen.runner.stage == Stage.DELIVERING
        else:  # (again after a trial a loaded machine held up)
            await present_until_answerable(pilot, screen)
        await pilot.press("escape", "escape")
        assert await until(pilot, lambda: screen.runner.done), _text(screen)
        assert not screen.stim.state.active
        paths = screen.prepared.paths
    rows, _ = read_rows(paths.tsv)
    delivered = [e for e in read_journal(paths.journal) if e["event"] == "deliver"]
    assert len(rows) == len(delivered)  # each of the journal's deliveries has its row
    (row,) = not_held_up(rows)  # those a loaded machine held up before it are the others
    assert not row.valid and row.interrupted and row.response is None
    assert row.pads_delivered != "n/a" and row.invalid_reason


async def test_a_log_that_cannot_be_written_stops_the_screen_s_session(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno
    import os

    app = _app(subject, speed=10.0)
    fsync = os.fsync
    full = {"on": False}

    def failing_fsync(fd: int) -> None:
        if full["on"] and os.readlink(f"/proc/self/fd/{fd}").endswith("_beh.tsv"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        fsync(fd)

    monkeypatch.setattr(os, "fsync", failing_fsync)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        await present_until_answerable(pilot, screen, press=Pilot.press)
        full["on"] = True  # the disk fills before the answer is written
        key = screen.runner.protocol.classes[0].key
        await pilot.press(key)
        assert await until(pilot, lambda: screen.runner.done), _text(screen)
        text = _text(screen)
        assert "cannot write" in text and "ENOSPC" in text, text
        assert screen.stim.state.stopped and not screen.stim.state.active
        await pilot.press("space")  # nothing more is presented
        assert screen.runner.done and not screen.stim.state.active


@pytest.mark.parametrize("how", ["f12", "SIGHUP"])
async def test_a_stop_during_the_stimulus_keeps_its_row(subject: str, how: str) -> None:
    """F12 (or a stop signal: the terminal closed) while the box runs the stimulus: the
    subject felt part of it, so it keeps its row (valid=0, interrupted=1) and is presented
    again at the end of the phase, as after Escape and in a headless session. The pause
    dropped it (the trial came again as if never presented), and the journal said "F12"
    for a closed terminal."""
    import os
    import signal

    app = _app(subject, speed=1.0)  # real time: the stimulus lasts about a second
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        await press_now(pilot, "space")  # press() may wait out the stimulus (idle waits)
        assert await until(pilot, lambda: bool(screen.stim.state.active)), _text(screen)
        assert screen.runner.stage == Stage.DELIVERING
        paths = screen.prepared.paths
        dev = screen.stim.simulator
        if how == "f12":
            await press_now(pilot, "f12")
        else:
            os.kill(os.getpid(), getattr(signal, how))
        assert await until(pilot, lambda: not dev.stimulating())
        assert await until(pilot, lambda: len(read_rows(paths.tsv)[0]) == 1)
        if how == "f12":
            await pilot.press("a")  # rearm: the next trial, this one comes again at the end
            assert await until(pilot, lambda: screen.runner.stage == Stage.READY)
            assert screen.runner.current.trial == 2
    rows, _ = read_rows(paths.tsv)
    (row,) = rows
    assert row.trial == 1 and not row.valid and row.interrupted and row.response is None
    assert row.pads_delivered != "n/a" and row.invalid_reason
    stops = [e for e in read_journal(paths.journal) if e["event"] == "emergency_stop"]
    assert [e["reason"] for e in stops] == ["F12" if how == "f12" else f"signal {how}"]


async def test_a_pause_during_the_stimulus_keeps_its_row(subject: str) -> None:
    """#24 item 9: every presentation that sent a stimulating state is a row; a pause
    mid-stimulus dropped it (the trial came again as if never presented)."""
    app = _app(subject, speed=1.0)  # real time: the stimulus lasts about a second
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        await press_now(pilot, "space")
        assert await until(pilot, lambda: bool(screen.stim.state.active)), _text(screen)
        paths, dev = screen.prepared.paths, screen.stim.simulator
        await press_now(pilot, "p")
        assert await until(pilot, lambda: not dev.stimulating())
        assert await until(pilot, lambda: len(read_rows(paths.tsv)[0]) == 1)
        assert screen.runner.stage == Stage.PAUSED
    (row,) = read_rows(paths.tsv)[0]
    assert row.trial == 1 and not row.valid and row.interrupted and row.response is None
    assert row.pads_delivered != "n/a" and row.invalid_reason == "stimulus stopped: paused"


async def test_a_recording_that_cannot_be_written_stops_the_screen_s_session(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The simulated hand's e-skin recording is a session file too: when the disk refuses
    it, the screen stops and presents nothing more, as for the trial log. It marked that
    trial "stopped" and let Space present again, each stimulus going out to the subject and
    each failing to be recorded."""
    import errno
    import os

    from psychotact.model.protocol import PhaseId
    from psychotact.session.setup import Request

    fsync = os.fsync
    full = {"on": False}

    def failing_fsync(fd: int) -> None:
        if full["on"] and os.readlink(f"/proc/self/fd/{fd}").endswith("_physio.tsv.gz"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        fsync(fd)

    monkeypatch.setattr(os, "fsync", failing_fsync)
    req = Request(
        subject=subject,
        task="PD",
        phases=(PhaseId.VALIDATION,),
        source="sim-hand",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req, speed=10.0))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        full["on"] = True  # the disk fills during the first presentation
        await pilot.press("space")
        assert await until(pilot, lambda: screen.runner.done), _text(screen)
        text = _text(screen)
        assert "cannot write" in text and "ENOSPC" in text and "_physio" in text, text
        assert screen.stim.state.stopped and not screen.stim.state.active
        await written(pilot, screen)
        presented = len(read_rows(screen.prepared.paths.tsv)[0])
        await pilot.press("space")  # nothing more is presented
        assert await handled(pilot)
        assert screen.runner.done and not screen.stim.state.active
        await written(pilot, screen)
        assert len(read_rows(screen.prepared.paths.tsv)[0]) == presented


def _driven(monkeypatch: pytest.MonkeyPatch, drive) -> None:
    """``psychotact session`` (no --observer) runs the app through ``drive(pilot, screen)``
    under Pilot instead of a terminal; what the command does after the app is its own."""
    import asyncio

    import psychotact.tui.app as tui_app

    def run_app(app: PsychotactApp) -> int:
        async def go() -> int:
            async with app.run_test(size=(160, 50)) as pilot:
                screen = app.screen
                assert isinstance(screen, SessionScreen)
                await drive(pilot, screen)
                await pilot.press("escape")  # back to the dashboard
                assert await until(pilot, lambda: app.screen is not screen)
                await pilot.press("q")
            return app.return_code or 0

        try:
            return asyncio.run(go())
        finally:
            app.stop_everything("app exit")

    monkeypatch.setattr(tui_app, "run_app", run_app)


SESSION = ["session", "--subject", "P2", "--task", "PD", "--phases", "validation"]
ON_PADS = ["--source", "pads", "--amplitude", "1.5", "--repetitions", "1", "--seed", "4"]


async def _abort(pilot, screen: SessionScreen) -> None:
    assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
    await pilot.press("enter")
    await present_until_answerable(pilot, screen)
    await pilot.press("escape", "escape")
    assert await until(pilot, lambda: screen.runner.done), _text(screen)
    await written(pilot, screen)


async def _leave_at_once(pilot, screen: SessionScreen) -> None:
    assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)


async def _complete(pilot, screen: SessionScreen) -> None:
    assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
    await pilot.press("enter")
    key = screen.runner.protocol.classes[0].key
    while not screen.runner.done:
        stage = screen.runner.stage
        await pilot.press("space" if stage in (Stage.READY, Stage.ANSWERED) else key)
        assert await until(pilot, lambda s=stage: screen.runner.stage != s), _text(screen)
    await written(pilot, screen)


def test_the_session_command_on_the_screen_exits_0_once_its_session_completes(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from psychotact.cli import main

    _driven(monkeypatch, _complete)
    assert main([*SESSION, *ON_PADS]) == 0


@pytest.mark.parametrize("drive", [_abort, _leave_at_once], ids=["aborted", "left"])
def test_the_session_command_on_the_screen_exits_1_unless_its_session_completes(
    subject: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], drive
) -> None:
    """Issue 31, item 8: aborting a ``psychotact session`` started without an observer
    exited 0; the README (and the headless session) say 1 for a run that did not complete."""
    from psychotact.cli import main

    _driven(monkeypatch, drive)
    capsys.readouterr()
    assert main([*SESSION, *ON_PADS]) == 1
    err = capsys.readouterr().err
    why = "(aborted)" if drive is _abort else "(left before its first stimulus)"
    assert f"psychotact: sub-P2 ses-01 PD did not complete {why}" in err, err
