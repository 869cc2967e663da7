"""The app tests' steps hold what they claim: a trial a loaded machine held up is presented
again, and nothing else is let through."""

from __future__ import annotations

from pathlib import Path

import pytest

from psychotact.model.protocol import PhaseId
from psychotact.session.runner import Stage
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import held_up, hold_up, present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text
from tests.waiting import until


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("P1")


async def _ready(pilot, screen: SessionScreen) -> None:
    assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
    await pilot.press("enter")  # leave the introduction
    assert await until(pilot, lambda: screen.runner.stage == Stage.READY)


async def test_a_held_up_trial_is_presented_again_and_the_next_one_answered(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    hold_up(monkeypatch, 1, 2)
    app = session_app(subject, 20, reps=1)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        await _ready(pilot, screen)
        r = screen.runner
        await present_until_answerable(pilot, screen)
        assert r.stage == Stage.RESPONDING and r.current.trial == 3
        assert [(row.trial, held_up(row)) for row in r.rows] == [(1, True), (2, True)]
        again = r.queues[PhaseId.VALIDATION][-2:]
        assert [q.requeued_from for q in again] == [1, 2]  # presented again at the end


@pytest.mark.parametrize(
    ("held", "reason", "says"),
    [
        ((1, 2, 3), "", "3 presentations in a row were held up"),
        ((1,), "pads 3 not acknowledged", "pads 3 not acknowledged"),
    ],
    ids=["held up 3 times", "another fault"],
)
async def test_nothing_else_is_let_through(
    subject: str, monkeypatch: pytest.MonkeyPatch, held: tuple[int, ...], reason: str, says: str
) -> None:
    hold_up(monkeypatch, *held, reason=reason)
    app = session_app(subject, 20, reps=1)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        await _ready(pilot, screen)
        with pytest.raises(AssertionError, match=says):
            await present_until_answerable(pilot, screen)


async def test_no_toasts_waits_for_a_notification_still_on_its_way(data_dir: Path) -> None:
    """A handler that notifies and then changes the screen (the results' export) leaves its
    notification in the app's queue: the wait for no toasts clears it only once it came, so
    no toast shows after the wait (cleared at once, as before, the toast came after it)."""
    from textual.widgets._toast import Toast

    from psychotact.config import Settings
    from tests.tui.snapshot_app import SnapshotApp
    from tests.tui.test_screen_snapshots import _no_toasts

    app = SnapshotApp(Settings(data_dir=data_dir))
    async with app.run_test(size=(100, 30), notifications=True) as pilot:  # as snapshots
        await pilot.pause()
        app.notify("wrote 21 files", timeout=30)  # posted, not yet handled
        assert await until(pilot, _no_toasts(app))
        for _ in range(5):  # what was in the queue has been handled: no toast came
            await pilot.pause()
            assert not app.screen.query(Toast)
