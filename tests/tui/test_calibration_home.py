"""The home screen's key c opens the calibration screen for the selected subject."""

from __future__ import annotations

import time
from pathlib import Path

from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.calibration import CalibrationScreen
from tests.calibration.small_subject import make_subject


async def test_key_c_opens_calibration_for_the_selected_subject(data_dir: Path) -> None:
    make_subject(data_dir)
    app = PsychotactApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.pause()
        await pilot.press("c")
        screen = app.screen
        assert isinstance(screen, CalibrationScreen)
        deadline = time.monotonic() + 10
        while screen.presenter is None:
            assert time.monotonic() < deadline
            await pilot.pause(0.05)
        info = str(screen.query_one("#cal-info").render())
        assert "sub-t1" in info and "preset classic" in info and "pad 1" in info
        await pilot.press("p")  # before any answer the preset may change
        assert screen.proc is not None and screen.proc.plan.preset == "fast"
        assert screen._emergency in app.stop_handlers
        await pilot.press("escape")
        assert not isinstance(app.screen, CalibrationScreen)
        assert screen._emergency not in app.stop_handlers
