"""The session screen's state (stage, stop latch, connection) redraws what it changes, never
the whole screen: each is drawn by the widgets that show it (SessionView._refresh), and a
whole-screen repaint for each of them drew all of a 160x50 screen several times a trial
(bench ui: 105 of 128 full updates in a minute of sessions)."""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.clock import MockClock
from textual.pilot import Pilot
from textual.widgets import ProgressBar, Static
from textual.widgets._progress_bar import Bar

from psychotact.session.runner import Stage
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import not_held_up, present_until_answerable, whole_repaints
from tests.tui.session_app import new_subject, session_app, shown_text
from tests.waiting import until


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("P1")


async def test_a_new_stage_or_stop_redraws_its_lines_not_the_whole_screen(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    app = session_app(subject, 20)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
        whole = whole_repaints(screen, monkeypatch)  # every repaint asked of the whole screen
        # Each set and what its watcher draws happen at once, on this thread: nothing
        # else (a focus change, a resize) can ask for a repaint in between.
        changes = (("stage", Stage.PAUSED), ("stim_stopped", True), ("connection", "failed: x"))
        for name, value in changes:
            setattr(screen, name, value)
            assert whole == [], name


async def test_the_progress_bar_is_redrawn_only_when_the_session_progresses(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Textual's ProgressBar animated at 15 frames a second while the session prepared
    (no total yet), then re-estimated its (hidden) ETA and redrew itself once a second and
    at every refresh of the screen's lines."""
    app = session_app(subject, 20)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        bar = screen.query_one("#progress", ProgressBar)
        assert bar.query_one(Bar).auto_refresh is None  # not animated, even while preparing
        assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
        await pilot.press("enter")  # leave the introduction
        await present_until_answerable(pilot, screen, press=Pilot.press)
        await pilot.press("1")
        assert await until(pilot, lambda: len(not_held_up(screen.runner.rows)) == 1)
        assert bar.progress == len(screen.runner.rows)  # with any a loaded machine held up
        drawn: list[object] = []
        refresh = bar.refresh

        def counted(*regions, **flags):  # type: ignore[no-untyped-def]
            drawn.append(flags)
            return refresh(*regions, **flags)

        monkeypatch.setattr(bar, "refresh", counted)
        # what the bar's own once-a-second timer calls, and the screen's lines redrawn,
        # the session where it was, on this thread: nothing else happens in between
        bar._clock = MockClock(bar._clock.time + 5.0)
        bar.update()
        screen._refresh()
        assert drawn == []


async def test_a_line_whose_words_change_lays_the_screen_out_only_when_its_height_changes(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each layout renders every widget of the screen again; the status line's words change
    with the stimulator's state and the prompt's with every stage, mostly on as many lines."""
    app = session_app(subject, 20)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
        prompt = screen.query_one("#prompt", Static)
        screen._show("#prompt", "Space: present")
        assert await until(pilot, lambda: prompt.size.height == 1 and not screen._layout_required)
        layouts: list[str] = []  # every line that asked for a layout
        for selector in ("#prompt", "#status"):
            line = screen.query_one(selector, Static)

            def counted(*regions, _refresh=line.refresh, _name=selector, **flags):  # type: ignore[no-untyped-def]
                if flags.get("layout"):
                    layouts.append(_name)
                return _refresh(*regions, **flags)

            monkeypatch.setattr(line, "refresh", counted)
        # other words on as many lines: only the line is redrawn
        screen._show("#status", "elapsed 0:00:07   stimulator STOPPED (a rearms)   e-skin: sim")
        screen._show("#prompt", "Answered: Index.  Space: next stimulus   x: invalid")
        assert layouts == []
        # more lines: the screen is laid out again (what is below moves down)
        screen._show("#prompt", "Stopped.\nstopped by F12; a rearms\nnothing is presented")
        assert layouts == ["#prompt"]
        assert await until(pilot, lambda: prompt.size.height == 3)
