import tomllib
from pathlib import Path

import pytest
from textual.widgets import Input

from psychotact.config import Settings, load_settings
from psychotact.files.datadir import config_path
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.settings import SettingsScreen


def _text(app: PsychotactApp, selector: str) -> str:
    return str(app.screen.query_one(selector).render())


async def test_edit_and_save_settings(tmp_path: Path) -> None:
    app = PsychotactApp(Settings(data_dir=tmp_path / "d"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        assert isinstance(app.screen, SettingsScreen)
        cap = app.screen.query_one("#set-global_cap_ma", Input)
        cap.value = "12"  # above the device's 10 mA: refused
        await pilot.press("ctrl+s")
        assert "not saved" in _text(app, "#settings-status")
        assert not config_path().exists()
        cap.value = "4.5"
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert tomllib.loads(config_path().read_text())["global_cap_ma"] == 4.5
        assert app.settings.global_cap_ma == 4.5
        driver = app.stimulators.wait(30)
        assert driver is not None and driver.caps.global_cap_ma == 4.5  # the live driver too


async def test_environment_overrides_are_shown_and_locked(tmp_path: Path) -> None:
    # conftest sets PSYCHOTACT_DATA_DIR for every test
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        assert app.screen.query_one("#set-data_dir", Input).disabled
        assert "$PSYCHOTACT_DATA_DIR" in _text(app, "#note-data_dir")


async def test_the_file_in_force_is_shown_and_saved_without_the_runs_overrides(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Defect 1: --config wins, the command line's --data-dir is never written into it."""
    monkeypatch.delenv("PSYCHOTACT_DATA_DIR")
    cfg = tmp_path / "cfg.toml"
    cfg.write_text('eskin = "sim://"\n')
    settings = load_settings(cfg, data_dir=tmp_path / "run-only")
    app = PsychotactApp(settings.overridden("stimulator", "sim://", "--stimulator"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        assert str(cfg) in _text(app, "#settings-file")
        assert "--config" in _text(app, "#settings-file")
        assert app.screen.query_one("#set-data_dir", Input).disabled
        assert "this run only: --data-dir" in _text(app, "#note-data_dir")
        assert "--stimulator" in _text(app, "#note-stimulator")
        app.screen.query_one("#set-global_cap_ma", Input).value = "3.5"
        await pilot.press("ctrl+s")
        await pilot.pause()
        saved = tomllib.loads(cfg.read_text())
        assert saved == {"eskin": "sim://", "global_cap_ma": 3.5}  # no data_dir, no stimulator
        assert not config_path().exists()  # not the default file
        assert app.settings.data_dir == tmp_path / "run-only"  # the override still holds
        assert app.settings.global_cap_ma == 3.5


async def test_unknown_profile_and_short_watchdog_are_refused_with_the_reason(
    tmp_path: Path,
) -> None:
    app = PsychotactApp(Settings(data_dir=tmp_path / "d"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        profile = app.screen.query_one("#set-stimulator_profile", Input)
        profile.value = "tactilitabc"
        await pilot.press("ctrl+s")
        status = _text(app, "#settings-status")
        assert "not saved" in status and "no stimulator profile 'tactilitabc'" in status
        assert not config_path().exists()
        profile.value = "tactility64"
        app.screen.query_one("#set-watchdog_s", Input).value = "0.1"
        await pilot.press("ctrl+s")
        status = _text(app, "#settings-status")
        assert "not saved" in status and "watchdog_s" in status and "0.4" in status
        assert not config_path().exists()


async def test_settings_help_keeps_its_brackets(tmp_path: Path) -> None:
    """Defect 5: '[detector]' and '[keys]' were eaten as markup."""
    app = PsychotactApp(Settings(data_dir=tmp_path / "d"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        text = _text(app, "#settings-tables")
        assert "[detector]" in text and "[keys]" in text
