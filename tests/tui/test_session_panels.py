"""What the session screen shows around the trials: no empty class box where no class
is to apply (the introduction, an abort), and a trial count that is true after an abort."""

from __future__ import annotations

from textual.pilot import Pilot

from psychotact.model.protocol import PhaseId
from psychotact.session.runner import Stage
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text
from tests.waiting import until


async def test_the_class_panel_shows_only_with_a_class_to_apply() -> None:
    """Issue 31: in the introduction and after an abort the class panel was an empty
    four-line box; after the abort the trial line read one trial more than the phase has."""
    app = session_app(new_subject("P1"), 50, task="FD", phases=(PhaseId.SUPERVISED,), reps=1)
    async with app.run_test(size=(100, 30)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        panel = screen.query_one("#class-panel")
        assert screen.runner is not None and screen.runner.stage == Stage.INTRODUCTION
        assert await until(pilot, lambda: "6 trials" in shown_text(screen)), shown_text(screen)
        assert not panel.display
        await pilot.press("enter")  # the first trial: its class is to apply
        assert await until(pilot, lambda: panel.display)
        assert "Apply: " in str(screen.query_one("#apply").content)
        # a stimulus goes out: an abort now has a trial to keep (and those a loaded machine
        # held up before it, presented again, theirs)
        await present_until_answerable(pilot, screen, press=Pilot.press)
        ran = len(screen.runner.rows) + 1
        await pilot.press("escape", "escape")  # the first asks, the second aborts
        assert await until(pilot, lambda: screen.runner.stage == Stage.ABORTED)
        assert await until(pilot, lambda: not panel.display)
        trials = "1 trial" if ran == 1 else f"{ran} trials"
        line = f"aborted after {trials}: a resume presents the 6 left"  # not "7 trials"
        assert await until(pilot, lambda: line in shown_text(screen)), shown_text(screen)
