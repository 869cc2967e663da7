"""The session screen serves the subject's screen and says whether one is attached."""

from __future__ import annotations

import json
import socket
from pathlib import Path

from textual.pilot import Pilot
from textual.widgets import Static

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.model.protocol import PhaseId
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.subjectview import wire
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.subjectview.blind import names_class, options_line
from tests.tui.app_steps import not_held_up, present_until_answerable
from tests.waiting import until


def _status(screen: SessionScreen) -> str:
    return str(screen.query_one("#status", Static).content)


async def test_the_status_line_says_when_a_subject_view_is_attached(data_dir: Path) -> None:
    assert main(["subject", "new", "V1"]) == 0
    req = Request(
        subject="V1",
        task="FD",
        phases=(PhaseId.SUPERVISED,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    # At speed 50 a loaded machine's box can miss pads: the trial is invalid, not RESPONDING.
    app = PsychotactApp(load_settings(), start=lambda a: SessionScreen(a, req, speed=10))
    path = wire.socket_path(data_dir, "V1")
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        assert await until(pilot, lambda: "subject view: not attached" in _status(screen))
        view = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        view.connect(str(path))
        view.settimeout(5.0)
        assert await until(pilot, lambda: "subject view: 1 attached" in _status(screen))
        await pilot.press("enter")  # leave the introduction
        await present_until_answerable(pilot, screen, press=Pilot.press)
        presented = screen.runner.protocol.stim_class(screen.runner.stimulus or "")
        stimulus = presented.label
        await pilot.press(presented.key)
        buf = b""
        while b"it was" not in buf or not buf.endswith(b"\n"):
            chunk = view.recv(65536)
            assert chunk, buf
            buf += chunk
        views = [json.loads(line) for line in buf.splitlines() if line.strip()]
        assert views[0]["type"] == "hello" and views[0]["subject"] == "V1"
        before = [v for v in views if v["type"] == "view"][:-1]
        protocol = screen.runner.protocol
        assert before and not any(
            names_class(v["text"], protocol, presented.id, options_line(protocol)) for v in before
        )
        assert views[-1]["feedback"] == f"Correct — it was {stimulus}."
        view.close()
        assert await until(pilot, lambda: "subject view: not attached" in _status(screen))
    assert not path.exists(), "the screen removes its socket when it closes"


async def test_undo_after_supervised_feedback_is_refused_and_the_view_never_retracts_silently(
    data_dir: Path,
) -> None:
    """Issue 24, item 18: the subject view had shown "Incorrect — it was Ring"; Backspace took
    the row back and the next answer was made knowing the answer. Now Backspace is refused
    (the first answer stands, on disk and on the subject's screen); x marks the trial
    invalid, keeping its row, and the subject's next screen says the answer does not count."""
    from psychotact.session.log import read_rows

    assert main(["subject", "new", "V2"]) == 0
    req = Request(
        subject="V2",
        task="FD",
        phases=(PhaseId.SUPERVISED,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = PsychotactApp(load_settings(), start=lambda a: SessionScreen(a, req, speed=10))
    path = wire.socket_path(data_dir, "V2")
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        view = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        view.connect(str(path))
        view.settimeout(5.0)
        seen: list[dict] = []
        buf = b""

        def read_until(done) -> None:
            nonlocal buf
            while not done():
                chunk = view.recv(65536)
                assert chunk, buf
                buf += chunk
                *lines, buf = buf.split(b"\n")
                seen.extend(json.loads(line) for line in lines if line.strip())

        await pilot.press("enter")
        await present_until_answerable(pilot, screen, press=Pilot.press)
        protocol = screen.runner.protocol
        wrong = next(c for c in protocol.classes if c.id != screen.runner.stimulus)
        await pilot.press(wrong.key)
        read_until(lambda: any("Incorrect" in v.get("feedback", "") for v in seen))
        tsv = screen.prepared.paths.tsv
        await pilot.press("backspace")
        await pilot.pause()
        assert "not undone" in screen.message and "seen the feedback" in screen.message
        assert screen.runner.stage == Stage.ANSWERED
        rows, _ = read_rows(tsv)
        assert [r.response for r in not_held_up(rows)] == [wrong.id]
        assert "Backspace: undo" not in str(screen.query_one("#prompt", Static).content)
        shown = len(seen)
        await pilot.press("x")
        read_until(lambda: any(v.get("notice") for v in seen[shown:]))
        after = [v for v in seen[shown:] if v.get("type") == "view"]
        assert (
            after[-1]["notice"] == "Your last answer does not count; that trial comes again later."
        )
        rows, _ = read_rows(tsv)
        assert [(r.response, r.valid) for r in not_held_up(rows)] == [(wrong.id, False)]
        view.close()
