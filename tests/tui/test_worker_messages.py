"""Workers answer with Messages: what a screen draws is set on the UI thread only.

Every attribute assignment on the session, calibration and live screens is
recorded with its thread while a session connects, presents, is answered and is
rearmed after a stop, while a calibration connects, pulses and is rearmed after
a stop, and while the live screen claims the stimulator; none may come from a
worker thread. And once a session has ended (aborted or complete), the footer
offers none of its keys.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from textual.pilot import Pilot

from psychotact.calibration.presenter import prepare as prepare_calibration
from psychotact.calibration.record import StimulationSettings
from psychotact.config import Settings, load_settings
from psychotact.session.runner import Stage
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.calibration import CalibrationScreen
from psychotact.tui.screens.live import LiveScreen
from psychotact.tui.screens.session import SessionScreen
from tests.calibration.small_subject import make_subject
from tests.tui.app_steps import not_held_up, present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text
from tests.waiting import until

SESSION_KEYS = {"space", "enter", "backspace", "r", "x", "p"}  # Present, Next, Undo, ...


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("P3")


Assignment = tuple[str, str]  # (attribute, thread name)


@pytest.fixture
def off_ui_thread(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Assignment]]:
    """Assignments to the screens' attributes made on any thread but the UI's (this one)."""
    ui = threading.current_thread()
    seen: list[Assignment] = []
    for cls in (SessionScreen, CalibrationScreen, LiveScreen):
        original = cls.__setattr__

        def spy(self: object, name: str, value: object, original=original) -> None:
            if threading.current_thread() is not ui:
                seen.append((name, threading.current_thread().name))
            original(self, name, value)

        monkeypatch.setattr(cls, "__setattr__", spy)
    yield seen


_text = shown_text


def _footer_keys(app: PsychotactApp) -> set[str]:
    return {k for k, b in app.screen.active_bindings.items() if b.binding.show and b.enabled}


def _session(subject: str, speed: float = 20, reps: int = 5) -> PsychotactApp:
    # What is tested is who sets what, not the watchdog: a loaded machine may stall 1 s.
    settings = load_settings().model_copy(update={"watchdog_s": 10.0})
    return session_app(subject, speed, reps=reps, settings=settings)


async def test_session_workers_set_nothing_the_screen_draws(
    subject: str, off_ui_thread: list[Assignment]
) -> None:
    app = _session(subject)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        assert screen.connection == "ready"
        await pilot.press("enter")  # (again after a trial a loaded machine held up)
        await present_until_answerable(pilot, screen, press=Pilot.press)
        await pilot.press("2")  # an answer, and the next stimulus
        await present_until_answerable(pilot, screen, press=Pilot.press)
        assert len(not_held_up(screen.runner.rows)) == 1
        await pilot.press("f12")  # and a stop, rearmed: its wait is a worker's too
        assert await until(pilot, lambda: screen.stopped), _text(screen)
        await pilot.press("a")
        assert await until(pilot, lambda: not screen.stopped), _text(screen)
        assert "rearmed" in _text(screen)
    assert off_ui_thread == []


async def test_calibration_workers_set_nothing_the_screen_draws(
    data_dir: Path, off_ui_thread: list[Assignment]
) -> None:
    settings = Settings(data_dir=data_dir)
    stimulation = StimulationSettings(stimulus_s=0.2, interval_s=0.0)
    plan = prepare_calibration(
        make_subject(data_dir), "t1", settings, 10.0, stimulation=stimulation
    )
    app = PsychotactApp(settings, start=lambda a: CalibrationScreen(a, plan=plan))
    async with app.run_test(size=(200, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, CalibrationScreen)
        assert await until(pilot, lambda: screen.presenter is not None)
        await pilot.press("space")
        assert await until(pilot, lambda: screen.delivered is not None)
        assert not screen.pulsing
        await pilot.press("n")
        assert screen.proc is not None and len(screen.proc.entries) == 1
        await pilot.press("f12")  # and a stop, rearmed: its wait is a worker's too
        assert await until(pilot, lambda: screen.stopped and not screen.pulsing)
        await pilot.press("a")
        assert await until(pilot, lambda: not screen.stopped)
        assert "rearmed" in str(screen.query_one("#cal-status").render())
    assert off_ui_thread == []


async def test_the_live_screen_s_worker_sets_nothing_the_screen_draws(
    data_dir: Path, off_ui_thread: list[Assignment]
) -> None:
    app = PsychotactApp(load_settings().model_copy(update={"watchdog_s": 10.0}))
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("l")
        screen = app.screen
        assert isinstance(screen, LiveScreen)
        assert await until(pilot, lambda: screen.stim is not None and screen.live.loop is not None)
        assert "no pad is driven" not in screen.note and screen.note
        await pilot.press("escape")
    assert off_ui_thread == []


async def test_after_an_abort_the_footer_offers_no_session_keys(subject: str) -> None:
    app = _session(subject, speed=10)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")  # (again after a trial a loaded machine held up)
        await present_until_answerable(pilot, screen, press=Pilot.press)
        assert _footer_keys(app) >= SESSION_KEYS
        await pilot.press("escape", "escape")
        assert await until(pilot, lambda: screen.runner.done), _text(screen)
        await pilot.pause()
        assert not SESSION_KEYS & _footer_keys(app), _footer_keys(app)
        assert "escape" in _footer_keys(app)  # the way out stays
        rows = len(screen.runner.rows)
        await pilot.press("space", "backspace")  # and the keys do nothing
        assert screen.runner.done and len(not_held_up(screen.runner.rows)) == 1
        assert len(screen.runner.rows) == rows


async def test_after_the_last_trial_the_footer_offers_no_session_keys(subject: str) -> None:
    app = _session(subject, reps=1)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        r = screen.runner
        keys = [c.key for c in r.protocol.classes]
        while not r.done:
            if r.stage == Stage.PHASE_DONE:
                await pilot.press("enter")
                continue
            await present_until_answerable(pilot, screen, press=Pilot.press)
            await pilot.press(keys[0], "enter")
        await pilot.pause()
        assert not SESSION_KEYS & _footer_keys(app), _footer_keys(app)
        assert "escape" in _footer_keys(app)


async def test_the_session_screen_draws_what_a_devices_message_says(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The screen's connection line comes from the Message, not from the worker's hands."""
    from psychotact.tui.screens import session as session_screen
    from psychotact.tui.screens.session_work import DevicesFailed

    release = threading.Event()
    real_open = session_screen.open_devices

    def held_open(*args, **kwargs):
        release.wait(30)
        return real_open(*args, **kwargs)

    monkeypatch.setattr(session_screen, "open_devices", held_open)
    app = _session(subject)
    async with app.run_test(size=(160, 50)) as pilot:
        try:
            screen = app.screen
            assert isinstance(screen, SessionScreen)
            await pilot.press("enter")
            assert await until(pilot, lambda: "connecting to the stimulator" in _text(screen))
            screen.post_message(DevicesFailed("no box on COM9"))
            assert await until(pilot, lambda: "failed: no box on COM9" in _text(screen))
            assert screen.connection == "failed: no box on COM9" and screen.deliverer is None
        finally:
            release.set()  # the worker ends before the app does
