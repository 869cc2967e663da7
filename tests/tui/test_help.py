from pathlib import Path

from psychotact.config import Settings
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.help import HelpScreen


async def test_question_mark_opens_and_escape_closes_help(tmp_path: Path) -> None:
    app = PsychotactApp(Settings(data_dir=tmp_path))
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("question_mark")
        assert isinstance(app.screen, HelpScreen)
        await pilot.press("escape")
        assert not isinstance(app.screen, HelpScreen)


def test_help_names_every_screen_s_way_to_rearm() -> None:
    """It said "`a` rearms" everywhere; the stimulator console rearms with F8 (README)."""
    from psychotact.tui.screens.help import HELP_TEXT
    from psychotact.tui.screens.stim_console import StimConsoleScreen

    assert "**F8** on the stimulator" in HELP_TEXT
    assert any(b.key == "f8" and b.action == "rearm" for b in StimConsoleScreen.BINDINGS)
