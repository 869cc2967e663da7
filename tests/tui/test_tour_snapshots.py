"""The README tour's states at 100x30 that test_screen_snapshots does not picture (issue 31
item 3: "every screen of the tour in every state it reaches").

Walked in tmux as a new user would, the tour reaches these too: the session's introduction,
a validation answer (no feedback), the end of the session, an abort and the dashboard after
it, the set-up form offering the resume, the stimulator console after F12, the results'
warnings, the calibration asking before it is left and once every pad is done, and the
mapping editor's forearm after a change. The same fixed pictures as test_screen_snapshots
(its helpers: frozen elapsed time, the header's link state fixed, no toast, rows written).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from psychotact.analysis.synthetic import generate_study
from psychotact.calibration.limits import Response
from psychotact.calibration.matching import Judgement
from psychotact.calibration.procedure import Phase
from psychotact.config import Settings
from psychotact.model.protocol import PhaseId
from psychotact.session.runner import Stage
from tests.tui.snapshot_app import SnapshotApp
from tests.tui.test_screen_snapshots import (
    _calibration_app,
    _console_app,
    _no_toasts,
    _offers_rearm,
    _open_console,
    _session_present,
    _session_ready,
    _session_settled,
    _session_snapshot_app,
    _subject_app,
    header_says,
    here,  # noqa: F401  (the fixture: a temporary working folder)
    snap_of_valid,
)
from tests.waiting import until, workers_ended

SIZE = (100, 30)


@pytest.mark.usefixtures("here")
def test_session_introduction(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """The session's first screen: the introduction, Enter to start."""
    app = _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    async def introduction(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.deliverer is not None)
        assert screen.runner.stage == Stage.INTRODUCTION
        screen._refresh()

    assert snap_compare(app, terminal_size=SIZE, run_before=introduction)


@pytest.mark.usefixtures("here")
def test_session_validation_answered(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """A validation answer: taken, no word of its correctness, Backspace still undoes."""

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.VALIDATION)

    async def answer_one(pilot) -> None:
        screen = pilot.app.screen
        await _session_ready(pilot, screen)
        await _session_present(pilot, screen)
        await pilot.press("1")
        assert await until(pilot, lambda: screen.runner.stage == Stage.ANSWERED)
        await _session_settled(pilot, screen)

    assert snap_of_valid(snap_compare, monkeypatch, app, SIZE, answer_one)


@pytest.mark.usefixtures("here")
def test_session_complete(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """The end of a session: each phase's accuracy, Escape back."""

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.VALIDATION)

    async def every_trial(pilot) -> None:
        screen = pilot.app.screen
        await _session_ready(pilot, screen)
        r = screen.runner
        for k in range(1, r.trial_total + 1):
            await _session_present(pilot, screen)
            assert r.current.trial == k
            await pilot.press("1")
            assert await until(pilot, lambda: r.stage == Stage.ANSWERED)
        await pilot.press("space")
        assert await until(pilot, lambda: r.stage == Stage.FINISHED)
        await _session_settled(pilot, screen)

    assert snap_of_valid(snap_compare, monkeypatch, app, SIZE, every_trial)


async def _aborted(pilot) -> None:
    screen = pilot.app.screen
    await _session_ready(pilot, screen)
    await _session_present(pilot, screen)
    await pilot.press("escape", "escape")  # the first asks, the second aborts
    assert await until(pilot, lambda: screen.runner.stage == Stage.ABORTED)
    await _session_settled(pilot, screen)


@pytest.mark.usefixtures("here")
def test_session_aborted(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """After an abort: what ran, what a resume presents, Escape back."""

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    assert snap_of_valid(snap_compare, monkeypatch, app, SIZE, _aborted)


async def _back_home_after_an_abort(pilot) -> None:
    app = pilot.app
    await _aborted(pilot)
    session = app.screen
    await pilot.press("escape")
    assert await until(pilot, lambda: type(app.screen).__name__ == "HomeScreen")
    assert session is not app.screen


@pytest.mark.usefixtures("here")
def test_dashboard_after_an_abort(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """The dashboard with an unfinished session: its cell, and resume as the next step."""

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    async def back_home(pilot) -> None:
        await _back_home_after_an_abort(pilot)
        home = pilot.app.screen
        assert await until(pilot, lambda: "ses-01" in str(home.query_one("#detail").render())), str(
            home.query_one("#detail").render()
        )
        assert await workers_ended(pilot)
        await pilot.pause()

    assert snap_of_valid(snap_compare, monkeypatch, app, SIZE, back_home)


@pytest.mark.usefixtures("here")
def test_session_set_up_resume(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """The set-up form offering to resume the unfinished session, or start the next."""

    def app() -> SnapshotApp:
        return _session_snapshot_app(monkeypatch, PhaseId.SUPERVISED)

    async def form(pilot) -> None:
        app = pilot.app
        await _back_home_after_an_abort(pilot)
        await pilot.press("t")
        assert await until(pilot, lambda: bool(app.screen.query("#setup-resume")))
        resume = app.screen.query_one("#setup-resume")
        assert await until(pilot, lambda: resume.display)
        await pilot.pause()

    assert snap_of_valid(snap_compare, monkeypatch, app, SIZE, form)


@pytest.mark.usefixtures("here")
def test_stim_console_stopped(snap_compare, monkeypatch: pytest.MonkeyPatch) -> None:
    """The stimulator console after F12: STOPPED, and a to rearm in its footer."""
    app = _console_app(
        monkeypatch, "1.000000 > stim off", "1.000100 < Re:[] ok", "1.000200 ! emergency stop (F12)"
    )

    async def stop(pilot) -> None:
        console = await _open_console(pilot, app)
        await pilot.press("f12")
        assert await until(pilot, lambda: _offers_rearm(console))
        assert await until(pilot, _no_toasts(app))
        assert await until(pilot, lambda: header_says(app, app.stimulator_condition))
        console.refresh_view()

    assert snap_compare(app, terminal_size=SIZE, run_before=stop)


@pytest.mark.usefixtures("here")
def test_results_warnings(snap_compare) -> None:
    """The results' warnings, all of them (w)."""
    data = Path("data")
    generate_study(data, 3, tasks=["FD", "PD"], seed=7)
    app = SnapshotApp(Settings(data_dir=data))

    async def warnings(pilot) -> None:
        await pilot.press("a")
        assert await workers_ended(pilot)
        await pilot.press("w")
        assert await until(pilot, lambda: type(app.screen).__name__ == "ProblemsScreen")
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=warnings)


def _thresholds_in(app: SnapshotApp, pads: int) -> None:
    """``pads`` pads' thresholds answered in the engine (the look is what is tested)."""
    proc = app.screen.proc
    while len(proc.run.results) < pads and proc.phase == Phase.THRESHOLDS:
        p = proc.run.next_presentation()
        proc.respond(Response.FELT if p.amplitude_ma >= 1.3 else Response.NOT_FELT)


@pytest.mark.usefixtures("here")
def test_calibration_asks_before_leaving(snap_compare) -> None:
    """Escape during a calibration: it asks once more, and says every answer is kept."""
    app = _calibration_app()

    async def escape_once(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.presenter is not None)
        await pilot.press("space")  # one pulse presented and answered: begun
        assert await until(pilot, lambda: screen.delivered is not None and not screen.pulsing)
        await pilot.press("n")
        assert await until(pilot, lambda: bool(screen.proc.entries) and not screen.pulsing)
        await pilot.press("escape")
        assert await until(pilot, lambda: "Escape again" in str(screen.message)), (
            screen.message,
            screen.proc.entries,
        )
        assert await workers_ended(pilot)
        screen._refresh()

    assert snap_compare(app, terminal_size=SIZE, run_before=escape_once)


@pytest.mark.usefixtures("here")
def test_calibration_every_pad_done(snap_compare) -> None:
    """Thresholds and matching done: f writes the calibration file."""
    app = _calibration_app()

    async def all_done(pilot) -> None:
        screen = app.screen
        assert await until(pilot, lambda: screen.presenter is not None)
        proc = screen.proc
        _thresholds_in(app, len(proc.plan.pads))
        while proc.phase == Phase.MATCHING:
            proc.judge(Judgement.SAME)
        assert proc.phase not in (Phase.THRESHOLDS, Phase.MATCHING)
        screen.message = "snapshot"
        screen._refresh()

    assert snap_compare(app, terminal_size=SIZE, run_before=all_done)


@pytest.mark.usefixtures("here")
def test_mapping_editor_forearm_after_a_change(snap_compare) -> None:
    """The forearm (Tab), a pad marked unconnected there: the change said, u undoes."""
    app = _subject_app()

    async def forearm_then_unconnected(pilot) -> None:
        await pilot.press("m")
        editor = app.screen
        assert await until(pilot, lambda: type(editor).__name__ == "MappingEditorScreen")
        await pilot.press("tab", "n")
        assert await until(pilot, lambda: "(u undoes)" in editor.done_note)
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=forearm_then_unconnected)


@pytest.mark.usefixtures("here")
def test_live_stopped(snap_compare) -> None:
    """The live view after F12: STOPPED, no pad driven, a to rearm in its footer. The
    layout, not the moment: the e-skin's status frozen at once (test_live waits 20-90 s
    for a real baseline; the picture of that is its), and the claim given back before
    the stop, so the stimulator line does not count the box's changes of the moment."""
    import dataclasses

    import numpy as np

    from psychotact.model.hand import N_SENSORS

    app = _subject_app()

    async def stop(pilot) -> None:
        await pilot.press("l")
        screen = app.screen
        assert await until(pilot, lambda: type(screen).__name__ == "LiveScreen")
        live = screen.live
        live.stop()
        shown = dataclasses.replace(
            live.status(),
            phase="detect",
            progress=1.0,
            frames=12000,
            dropped=0,
            corrupt=0,
            latency_p50_ms=0.4,
            latency_p99_ms=1.2,
            noise_v=np.full(N_SENSORS, 0.0008),
            error=None,
        )
        live.status = lambda: shown
        assert await workers_ended(pilot)  # the claim made, then given back
        screen.seat.held.close()
        await pilot.press("f12")
        assert await until(pilot, lambda: _offers_rearm(screen))
        info = screen.query_one("#live-info")
        assert await until(pilot, lambda: "STOPPED (F12): a rearms" in str(info.render()))
        assert await until(pilot, lambda: "not driven" in str(info.render()))
        assert await until(pilot, _no_toasts(app))
        assert await until(pilot, lambda: header_says(app, app.stimulator_condition))
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=stop)


def _results_app() -> SnapshotApp:
    data = Path("data")
    generate_study(data, 3, tasks=["FD", "PD"], seed=7)
    return SnapshotApp(Settings(data_dir=data))


@pytest.mark.usefixtures("here")
def test_results_leave_out(snap_compare) -> None:
    """x on the results: which session, and the reason it is left out (its files stay)."""
    app = _results_app()

    async def leave_out(pilot) -> None:
        await pilot.press("a")
        assert await workers_ended(pilot)
        await pilot.press("x")
        assert await until(pilot, lambda: type(app.screen).__name__ == "LeaveOutScreen")
        assert await until(pilot, lambda: app.focused is not None)
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=leave_out)


@pytest.mark.usefixtures("here")
def test_results_exported(snap_compare) -> None:
    """e on the results: no dialog, the export runs at once; its line says what it wrote
    and where."""
    app = _results_app()

    async def export(pilot) -> None:
        await pilot.press("a")
        assert await workers_ended(pilot)
        results = app.screen
        await pilot.press("e")
        status = results.query_one("#results-status")
        assert await until(pilot, lambda: "wrote " in str(status.render()), 120)
        assert await until(pilot, _no_toasts(app))
        await pilot.pause()

    assert snap_compare(app, terminal_size=SIZE, run_before=export)
