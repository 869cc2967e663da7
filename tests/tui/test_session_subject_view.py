"""The session screen serves the subject's screen and says whether one is attached."""

from __future__ import annotations

import json
import socket
from pathlib import Path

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
        await pilot.press("space")
        assert await until(pilot, lambda: screen.runner.stage == Stage.RESPONDING)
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
