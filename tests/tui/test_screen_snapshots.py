"""Every screen at 100x30 and at 160x45: its key content and the F12 hint fit (defect 7).

Deterministic pictures: the header's link state is fixed (SnapshotApp), paths are
relative to a temporary working folder, and clocks that a screen shows are frozen.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from rich.text import Text
from textual.pilot import Pilot

from psychotact.analysis.synthetic import generate_study
from psychotact.calibration.limits import Response
from psychotact.calibration.presenter import prepare
from psychotact.calibration.procedure import Phase
from psychotact.calibration.record import StimulationSettings
from psychotact.config import Settings
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import PhaseId
from psychotact.model.subject import Subject
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.subjectview.live_view import LiveView
from psychotact.tui.screens.calibration import CalibrationScreen
from psychotact.tui.screens.session import SessionScreen
from tests.calibration.small_subject import make_subject
from tests.tui.app_steps import presented, sim_box
from tests.tui.snapshot_app import SnapshotApp
from tests.waiting import until, workers_ended

SIZES = [(100, 30), (160, 45)]


class _FrozenTime:
    """What the session screen reads for its elapsed-time line."""

    @staticmethod
    def monotonic() -> float:
        return 1000.0


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Work in a temporary folder so that every path on screen is relative."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PSYCHOTACT_CONFIG", "settings.toml")
    monkeypatch.delenv("PSYCHOTACT_DATA_DIR")
    return tmp_path


def header_says(app: Any, condition: str) -> bool:
    """Every header of the shown screen has the colour of ``condition``."""
    from textual.widgets import Header

    headers = app.screen.query(Header)
    return bool(headers) and all(h.has_class(f"-stim-{condition}") for h in headers)


def _subject_app(start: Callable | None = None) -> SnapshotApp:
    data = Path("data")
    SubjectStore(data).create(Subject(id="P1"))
    app = SnapshotApp(Settings(data_dir=data), start=start)
    app.selected_subject = "P1"
    return app


@pytest.mark.parametrize("size", SIZES)
def test_dashboard(snap_compare, here: Path, size: tuple[int, int]) -> None:
    assert snap_compare(_subject_app(), terminal_size=size)


@pytest.mark.parametrize("size", SIZES)
def test_mapping_editor(snap_compare, here: Path, size: tuple[int, int]) -> None:
    async def open_editor(pilot) -> None:
        await pilot.press("m", "right", "enter")
        await pilot.pause()

    assert snap_compare(_subject_app(), terminal_size=size, run_before=open_editor)


@pytest.mark.settings_as_shipped  # the picture shows the shipped defaults (the 1 s watchdog)
@pytest.mark.parametrize("size", SIZES)
def test_settings(snap_compare, here: Path, size: tuple[int, int]) -> None:
    async def open_settings(pilot) -> None:
        await pilot.press("o")
        await pilot.pause()

    assert snap_compare(_subject_app(), terminal_size=size, run_before=open_settings)


@pytest.mark.parametrize("size", SIZES)
def test_help(snap_compare, here: Path, size: tuple[int, int]) -> None:
    async def open_help(pilot) -> None:
        await pilot.press("question_mark")
        await pilot.pause()

    assert snap_compare(_subject_app(), terminal_size=size, run_before=open_help)


def _quiet_box(monkeypatch: pytest.MonkeyPatch) -> None:
    """The box says nothing of its own: its heartbeat (every 2.5-7.5 s) came in while a
    loaded machine was slow to take the picture, and the messages pane showed it."""
    real_init = SimulatedStimulator.__init__

    def quiet_box(self: SimulatedStimulator, *args: Any, **kw: Any) -> None:
        kw.setdefault("heartbeat_s", None)
        real_init(self, *args, **kw)

    monkeypatch.setattr(SimulatedStimulator, "__init__", quiet_box)


def _console_app(monkeypatch: pytest.MonkeyPatch, *traffic: str) -> SnapshotApp:
    """The subject's app on a quiet box whose console shows ``traffic`` as its traffic
    pane (that pane shows clock stamps: keep the layout, not the moment)."""
    from psychotact.tui.screens import stim_console

    fixed = Text("\n".join(traffic))
    monkeypatch.setattr(stim_console, "traffic_text", lambda lines: fixed)
    _quiet_box(monkeypatch)
    return _subject_app()


async def _open_console(pilot, app: SnapshotApp):  # type: ignore[no-untyped-def]
    """``s``: the console, once it shows the box's identity and its workers are done."""
    await pilot.press("s")
    console = app.screen
    assert await until(pilot, lambda: bool(console.query("#identity")))
    assert await until(pilot, lambda: "frequency:" in str(console.query_one("#identity").content))
    assert await workers_ended(pilot)
    return console


@pytest.mark.parametrize("size", SIZES)
def test_stim_console(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    app = _console_app(
        monkeypatch, "1.000000 > stim off", "1.000100 < Re:[] ok", "1.000200 > velec 1 *selected 0"
    )

    async def open_console(pilot) -> None:
        console = await _open_console(pilot, app)
        assert await until(pilot, lambda: header_says(app, app.stimulator_condition))
        console.refresh_view()  # the lines of now, not of the console's last tick

    assert snap_compare(app, terminal_size=size, run_before=open_console)


@pytest.mark.parametrize("size", SIZES)
def test_stim_console_after_a_pulse(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The console after one pulse on pad 1 (issue 31 item 3: the tour's state)."""
    from textual.widgets import Input

    from psychotact.tui.screens import stim_console

    fixed = Text("1.000000 > velec 1 *selected 0\n1.050000 > stim off\n1.050100 < Re:[] ok")
    monkeypatch.setattr(stim_console, "traffic_text", lambda lines: fixed)
    _quiet_box(monkeypatch)
    app = _subject_app()

    async def pulse_pad_1(pilot) -> None:
        await pilot.press("s")
        console = app.screen
        assert await until(pilot, lambda: bool(console.query("#ms")))
        console.query_one("#ms", Input).value = "50"
        await pilot.press("tab")
        console.pad = 1
        box = sim_box(app)
        await pilot.press("f5")
        assert await until(pilot, lambda: any(1 in e.pads for e in box.timeline))
        assert await until(pilot, lambda: not box.stimulating())
        assert await workers_ended(pilot)
        # the header's colour follows the stimulator at its next tick (0.5 s): under load
        # the snapshot caught it still "stimulating"
        assert await until(pilot, lambda: header_says(app, app.stimulator_condition))
        console.refresh_view()  # the pads of now (none on), not of the console's last tick

    assert snap_compare(app, terminal_size=size, run_before=pulse_pad_1)


@pytest.mark.parametrize("size", SIZES)
def test_results(snap_compare, here: Path, size: tuple[int, int]) -> None:
    data = Path("data")
    generate_study(data, 3, tasks=["FD", "PD"], seed=7)
    app = SnapshotApp(Settings(data_dir=data))

    async def open_results(pilot) -> None:
        await pilot.press("a")
        assert await workers_ended(pilot)

    assert snap_compare(app, terminal_size=size, run_before=open_results)


def _calibration_app() -> SnapshotApp:
    data = Path("data")
    settings = Settings(data_dir=data)
    store = make_subject(data)
    plan = prepare(
        store,
        "t1",
        settings,
        10.0,
        preset_name="fast",
        stimulation=StimulationSettings(stimulus_s=0.02, interval_s=0.0),
    )
    return SnapshotApp(settings, start=lambda a: CalibrationScreen(a, plan=plan))


@pytest.mark.parametrize("size", SIZES)
def test_calibration(snap_compare, here: Path, size: tuple[int, int]) -> None:
    app = _calibration_app()

    async def two_pads_in(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.presenter is not None)
        proc = screen.proc
        while len(proc.run.results) < 2:  # answered in the engine: the look is what is tested
            p = proc.run.next_presentation()
            proc.respond(Response.FELT if p.amplitude_ma >= 1.3 else Response.NOT_FELT)
        screen.message = "snapshot"
        screen._refresh()
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=two_pads_in)


@pytest.mark.parametrize("size", SIZES)
def test_calibration_matching(snap_compare, here: Path, size: tuple[int, int]) -> None:
    """The matching phase, with its own keys in the footer (issue 31 item 5)."""
    app = _calibration_app()

    async def thresholds_done(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.presenter is not None)
        proc = screen.proc
        while proc.phase == Phase.THRESHOLDS:  # answered in the engine
            p = proc.run.next_presentation()
            proc.respond(Response.FELT if p.amplitude_ma >= 1.3 else Response.NOT_FELT)
        screen.message = "snapshot"
        screen._refresh()

    assert snap_compare(app, terminal_size=size, run_before=thresholds_done)


@pytest.mark.parametrize("size", SIZES)
def test_session_set_up(snap_compare, here: Path, size: tuple[int, int]) -> None:
    async def open_form(pilot) -> None:
        await pilot.press("t")
        await pilot.pause()

    assert snap_compare(_subject_app(), terminal_size=size, run_before=open_form)


@pytest.mark.parametrize("size", SIZES)
def test_session_running(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    from psychotact.tui.screens import session_view

    monkeypatch.setattr(session_view, "time", _FrozenTime)
    req = Request(
        subject="P1",
        task="FD",
        phases=(PhaseId.SUPERVISED,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = _subject_app(start=lambda a: SessionScreen(a, req, speed=50))

    async def first_trial(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.deliverer is not None)
        await pilot.press("enter")
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=first_trial)


@pytest.mark.parametrize("size", SIZES)
def test_session_familiarization(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The familiarization phase: the hand and the forearm whole (issue 31 item 3)."""
    from psychotact.tui.screens import session_view

    monkeypatch.setattr(session_view, "time", _FrozenTime)
    req = Request(
        subject="P1",
        task="FD",
        phases=(PhaseId.FAMILIARIZATION,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = _subject_app(start=lambda a: SessionScreen(a, req, speed=50))

    async def first_class(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.deliverer is not None)
        await pilot.press("enter")
        assert await until(pilot, lambda: screen.runner.stage != Stage.INTRODUCTION)
        screen._refresh()

    assert snap_compare(app, terminal_size=size, run_before=first_class)


@pytest.mark.parametrize("size", SIZES)
def test_live(snap_compare, here: Path, size: tuple[int, int]) -> None:
    app = _subject_app()

    async def open_live(pilot) -> None:
        await pilot.press("l")
        screen = app.screen
        live = screen.live
        # the baseline's seconds of frames: at load 25 the reader took more than 20 s
        assert await until(pilot, lambda: live.status().noise_v is not None, 90)
        live.stop()
        shown = dataclasses.replace(
            live.status(),
            frames=12000,
            dropped=0,
            corrupt=0,
            latency_p50_ms=0.4,
            latency_p99_ms=1.2,
            noise_v=live.status().noise_v * 0 + 0.0008,
        )
        live.status = lambda: shown  # the layout, not the moment
        screen.seat.held.close()  # no claim: the layout, not the box's moment
        assert await until(
            pilot, lambda: "median 0.80 mV" in str(screen.query_one("#noise").render())
        )
        assert await until(
            pilot, lambda: "not driven" in str(screen.query_one("#live-info").render())
        )
        view = screen.query_one(LiveView)  # its own look at the frozen status
        assert await until(pilot, lambda: "frames 12000  dropped 0" in view.render().plain)

    assert snap_compare(app, terminal_size=size, run_before=open_live)


async def test_the_f12_hint_is_whole_on_every_screen(here: Path) -> None:
    from textual.widgets._footer import FooterKey

    from psychotact.tui.destinations import DESTINATIONS

    def stop_key_shown() -> bool:
        # Flush with the right edge: a gap there let the key underneath show ("stimk").
        keys = app.screen.query("FooterKey.-stop").results(FooterKey)
        return any(k.region.width >= len("f12 STOP stim") and k.region.right == 100 for k in keys)

    app = _subject_app()
    async with app.run_test(size=(100, 30)) as pilot:
        for dest in [None, *DESTINATIONS]:
            if dest is not None:
                app.open_destination(dest)
            assert await until(pilot, stop_key_shown), dest
            if dest is not None:
                app.pop_screen()
        await pilot.press("question_mark")
        assert await until(pilot, stop_key_shown)
        await pilot.press("escape")
        await pilot.press("N")  # the new-subject dialog: it hid the footer
        assert await until(pilot, lambda: type(app.screen).__name__ == "NewSubjectScreen")
        assert await until(pilot, stop_key_shown)


def _no_toasts(app: Any) -> Callable[[], bool]:
    """F12's toast goes after 4 s: on a loaded machine the picture caught it or not. The
    notifications are cleared on the app's message queue, after every notification posted
    so far (``notify`` posts one: a handler that notified and then changed the screen may
    still have it in the queue, and cleared before it arrived its toast would come after):
    until then, and while a toast shows, not yet."""
    from textual.widgets._toast import Toast  # not exported by textual.widgets

    cleared = False

    def clear() -> None:
        nonlocal cleared
        app.clear_notifications()
        cleared = True

    app.call_later(clear)
    return lambda: cleared and not app.screen.query(Toast)


@pytest.mark.parametrize("size", SIZES)
def test_new_subject_dialog(snap_compare, here: Path, size: tuple[int, int]) -> None:
    """The dialog N opens (issue 31 item 3: the tour's states), its input's cursor lit."""
    app = _subject_app()

    async def open_dialog(pilot) -> None:
        await pilot.press("N")
        assert await until(pilot, lambda: type(app.screen).__name__ == "NewSubjectScreen")
        assert await until(pilot, lambda: app.focused is not None)
        await pilot.pause()

    assert snap_compare(app, terminal_size=size, run_before=open_dialog)


def _offers_rearm(screen: Any) -> bool:
    shown = screen.active_bindings.get("a")
    return shown is not None and shown.enabled


def _session_snapshot_app(monkeypatch: pytest.MonkeyPatch, *phases: PhaseId) -> SnapshotApp:
    """FD on the pads, one repetition, its elapsed time frozen."""
    from psychotact.tui.screens import session_view

    monkeypatch.setattr(session_view, "time", _FrozenTime)
    req = Request(
        subject="P1",
        task="FD",
        phases=phases,
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    return _subject_app(start=lambda a: SessionScreen(a, req, speed=50))


async def _session_ready(pilot, screen: SessionScreen) -> None:
    from psychotact.session.runner import Stage

    assert await until(pilot, lambda: screen.deliverer is not None)
    await pilot.press("enter")
    assert await until(
        pilot, lambda: screen.runner is not None and screen.runner.stage == Stage.READY
    )


class HeldUp(Exception):
    """A presentation a loaded machine held up: the screen shows the trial after it now."""


async def _session_present(pilot, screen: SessionScreen) -> None:
    """Space, then the subject's turn. A trial a loaded machine held up (its row invalid,
    the trial presented again at the phase's end) ends the run before its picture, which
    would be of another trial: ``snap_of_valid`` runs the app again."""
    if not await presented(pilot, screen, press=Pilot.press):
        raise HeldUp


def snap_of_valid(
    snap_compare: Callable[..., bool],
    monkeypatch: pytest.MonkeyPatch,
    app: Callable[[], SnapshotApp],
    size: tuple[int, int],
    run_before: Callable[[Any], Any],
    runs: int = 3,
) -> bool:
    """``snap_compare`` of the app ``app()`` makes, after ``run_before``, pictured in a run
    whose every presentation went as planned: a run with one a loaded machine held up
    (``HeldUp``) ends before its picture is taken or compared, and the app runs again in a
    fresh working folder (the same relative paths, the same subject and seed), up to
    ``runs`` runs."""
    here = Path.cwd()
    for run in range(runs):
        if run:
            monkeypatch.chdir(here / f"run-{run + 1}")  # made below, before its app
        try:
            return snap_compare(app(), terminal_size=size, run_before=run_before)
        except HeldUp:
            (here / f"run-{run + 2}").mkdir()
    raise AssertionError(f"{runs} runs in a row had a trial a loaded machine held up")


async def _session_settled(pilot, screen: SessionScreen) -> None:
    """The rows on disk, the box idle, the lines drawn: nothing left that moves."""
    from tests.tui.session_app import written

    await written(pilot, screen)
    assert await until(pilot, lambda: screen.stim is not None and not screen.stim.state.active)
    screen._refresh()


@pytest.mark.parametrize("size", SIZES)
def test_session_answered(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A supervised trial answered: its feedback and the next step (issue 31 item 3)."""
    from psychotact.session.runner import Stage

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    async def answer_one(pilot) -> None:
        screen = pilot.app.screen
        await _session_ready(pilot, screen)
        await _session_present(pilot, screen)
        await pilot.press("1")
        assert await until(pilot, lambda: screen.runner.stage == Stage.ANSWERED)
        await _session_settled(pilot, screen)

    assert snap_of_valid(snap_compare, monkeypatch, app, size, answer_one)


@pytest.mark.parametrize("size", SIZES)
def test_session_stopped(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """After F12: STOPPED, the way out named, the rearm key in the footer (issue 31 item 3)."""
    app = _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    async def stop(pilot) -> None:
        screen = app.screen
        await _session_ready(pilot, screen)
        await pilot.press("f12")
        assert await until(pilot, lambda: screen.stopped and screen.stim.state.stopped)
        assert await until(pilot, _no_toasts(app))
        assert await until(pilot, lambda: _offers_rearm(screen))
        await _session_settled(pilot, screen)

    assert snap_compare(app, terminal_size=size, run_before=stop)


@pytest.mark.parametrize("size", SIZES)
def test_session_phase_end(
    snap_compare, here: Path, size: tuple[int, int], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Familiarization done, supervised next: the phase's summary (issue 31 item 3)."""
    from psychotact.session.runner import Stage

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.FAMILIARIZATION, PhaseId.SUPERVISED)

    async def familiarization_done(pilot) -> None:
        screen = pilot.app.screen
        await _session_ready(pilot, screen)
        r = screen.runner
        for k in range(1, r.trial_total + 1):  # Space goes on and presents the next class
            await _session_present(pilot, screen)
            assert r.current.trial == k
        await pilot.press("enter")
        assert await until(pilot, lambda: r.stage == Stage.PHASE_DONE)
        await _session_settled(pilot, screen)
        # the familiarization view stayed under the summary: the screen scrolled at 100x30
        assert screen.virtual_size.height <= screen.size.height

    assert snap_of_valid(snap_compare, monkeypatch, app, size, familiarization_done)


@pytest.mark.parametrize("size", SIZES)
def test_calibration_stopped(snap_compare, here: Path, size: tuple[int, int]) -> None:
    """The calibration after F12: STOPPED and its rearm key (issue 31 item 3)."""
    app = _calibration_app()

    async def stop(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.presenter is not None)
        await pilot.press("f12")
        assert await until(pilot, lambda: screen.stopped and screen.presenter.stim.state.stopped)
        assert await until(pilot, _no_toasts(app))
        assert await until(pilot, lambda: _offers_rearm(screen))
        assert await workers_ended(pilot)
        screen._refresh()

    assert snap_compare(app, terminal_size=size, run_before=stop)
