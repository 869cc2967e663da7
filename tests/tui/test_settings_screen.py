import tomllib
from pathlib import Path

from textual.widgets import Input

from psychotact.config import Settings, config_path
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.settings import SettingsScreen


async def test_edit_and_save_settings(tmp_path: Path) -> None:
    app = PsychotactApp(Settings(data_dir=tmp_path / "d"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        assert isinstance(app.screen, SettingsScreen)
        cap = app.screen.query_one("#set-global_cap_ma", Input)
        cap.value = "12"  # above the device's 10 mA: refused
        await pilot.press("ctrl+s")
        assert "not saved" in str(app.screen.query_one("#settings-status").render())
        assert not config_path().exists()
        cap.value = "4.5"
        await pilot.press("ctrl+s")
        await pilot.pause()
        assert tomllib.loads(config_path().read_text())["global_cap_ma"] == 4.5
        assert app.settings.global_cap_ma == 4.5
        driver = app.stimulators.wait(10)
        assert driver is not None and driver.caps.global_cap_ma == 4.5  # the live driver too


async def test_environment_overrides_are_shown_and_locked(tmp_path: Path) -> None:
    app = PsychotactApp(Settings(data_dir=tmp_path / "d"))
    async with app.run_test(size=(160, 40)) as pilot:
        await pilot.press("o")
        # conftest sets PSYCHOTACT_DATA_DIR for every test
        assert app.screen.query_one("#set-data_dir", Input).disabled
