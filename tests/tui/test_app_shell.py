"""The app shell: [keys] through the keymap (a swap too); run_app stops whatever happened."""

from __future__ import annotations

from pathlib import Path

import pytest

from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp, run_app
from psychotact.tui.screens.home import HomeScreen
from psychotact.tui.screens.mapping_editor import MappingEditorScreen
from psychotact.tui.screens.results import ResultsScreen
from tests.waiting import wait_for


def _settings(tmp_path: Path, **kw: object) -> Settings:
    return Settings(data_dir=tmp_path / "data", stimulator="sim://?heartbeat_s=0", **kw)


async def test_two_screens_can_swap_keys(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path, keys={"mapping": "a", "results": "m"}))
    assert app.key_problems == []
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("a")
        assert isinstance(app.screen, MappingEditorScreen)
        await pilot.press("escape")
        assert isinstance(app.screen, HomeScreen)
        await pilot.press("m")
        assert isinstance(app.screen, ResultsScreen)


def test_run_app_stops_stimulation_when_the_app_fails(tmp_path: Path) -> None:
    app = PsychotactApp(_settings(tmp_path))
    app.stimulators.connect()
    stim = app.stimulator
    assert stim is not None and stim.simulator is not None
    box = stim.simulator
    stim.set_active({3: 1.0})
    assert wait_for(lambda: box.stimulating() == {3: 1.0})

    def broken_run() -> None:  # fails before the app ever mounts (no on_unmount)
        raise RuntimeError("terminal unusable")

    app.run = broken_run  # type: ignore[method-assign]
    with pytest.raises(RuntimeError):
        run_app(app)
    assert box.stimulating() == {}
    assert stim.state.link == "closed"
