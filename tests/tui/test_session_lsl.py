"""The session screen with [lsl] enabled: the outlets follow the session, the header says
LSL, and they close with the screen (issue 15 point 3)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from textual.pilot import Pilot

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.lsl import outlets
from psychotact.model.protocol import PhaseId
from psychotact.session import lsl as session_lsl
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.lsl.fakelsl import FakeLsl
from tests.tui.app_steps import present_until_answerable
from tests.waiting import press_now, until

REAL_LOAD_PYLSL = outlets.load_pylsl


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> FakeLsl:
    (tmp_path / "settings.toml").write_text("[lsl]\nenabled = true\n", encoding="utf-8")
    fake = FakeLsl("ok")
    monkeypatch.setattr(outlets, "load_pylsl", lambda: fake.module)
    monkeypatch.setattr(session_lsl, "load_pylsl", lambda: fake.module)
    monkeypatch.setattr(outlets, "LINGER_S", 0.0)
    return fake


def _markers(fake: FakeLsl) -> list[dict]:
    return [json.loads(d[0]) for name, d, _ in list(fake.pushed) if name == "psychotact-markers"]


async def test_the_session_screen_streams_markers_and_shows_lsl_in_the_header(
    data_dir: Path, fake: FakeLsl
) -> None:
    assert main(["subject", "new", "P1"]) == 0
    req = Request(
        subject="P1",
        task="PD",
        phases=(PhaseId.VALIDATION,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = PsychotactApp(load_settings(), start=lambda a: SessionScreen(a, req))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        assert await until(pilot, lambda: "LSL" in app.sub_title), app.sub_title
        await pilot.press("enter")  # leave the introduction: session_start, phase_start
        assert screen.runner.stage == Stage.READY
        await present_until_answerable(pilot, screen, press=Pilot.press)
        held = len(screen.runner.rows)  # trials a loaded machine held up: presented again
        await pilot.press("2")
        assert await until(pilot, lambda: "response" in [m["event"] for m in _markers(fake)])
        events = [m["event"] for m in _markers(fake)]
        presented = ["stimulus_on", "stimulus_off"]
        assert events == ["session_start", "phase_start", *presented * (1 + held), "response"]
        assert _markers(fake)[-1]["response"] == "close85"
        stim = [d for name, d, _ in list(fake.pushed) if name == "psychotact-stim"]
        assert any(1.5 in d for d in stim)
        # F12 during the next stimulus: a stop marker, with its reason
        await press_now(pilot, "space")
        assert await until(pilot, lambda: screen.runner.stage == Stage.DELIVERING)
        await press_now(pilot, "f12")
        assert await until(pilot, lambda: "stop" in [m["event"] for m in _markers(fake)])
        stop = next(m for m in _markers(fake) if m["event"] == "stop")
        assert stop["trial"] == 2 + held and stop["reason"]
        await pilot.press("escape")
    assert app.lsl_status is None  # the outlets closed with the screen


@pytest.mark.parametrize("why", ["speed", "no pylsl"])
async def test_the_screen_refuses_lsl_it_cannot_run_before_writing_anything(
    data_dir: Path, fake: FakeLsl, monkeypatch: pytest.MonkeyPatch, why: str
) -> None:
    assert main(["subject", "new", "P1"]) == 0
    if why == "no pylsl":
        monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl fails
        monkeypatch.setattr(session_lsl, "load_pylsl", REAL_LOAD_PYLSL)
    req = Request(subject="P1", task="PD", source="pads", amplitude_ma=1.5, repetitions=1)
    speed = 20.0 if why == "speed" else 1.0
    app = PsychotactApp(load_settings(), start=lambda a: SessionScreen(a, req, speed=speed))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert await until(pilot, lambda: screen.error is not None)
        words = "LSL needs real time" if why == "speed" else "pip install 'psychotact[lsl]'"
        assert words in screen.error
    assert not (data_dir / "sub-P1" / "ses-01").exists()
