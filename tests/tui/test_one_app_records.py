"""One app, a lab's afternoon on the simulated devices, and every file it wrote judged
against what the box itself ran (issue 24, Done when).

In one app: a calibration left unfinished, console pulses, the live view, sessions of two
subjects (one on a partial calibration, run anyway, with a trial the experimenter marks
invalid and one cut by F12; one with a trial its held-up process switched off late,
then aborted), then ``export bids``. Then:

* every trial log row: ``valid=1`` exactly when the simulated box's own timeline shows the
  trial's planned pads (those with a working amplitude), at their amplitudes, for the
  planned time, and nothing else; ``valid=0`` only for a stated reason the box or the
  experimenter gave; every stimulation the box ran during a session is some row's;
* every events file: exactly what the box ran inside its session's window, onsets from 0;
* the official validator (``bids-validator-deno``) accepts the export: no error, and no
  warning once the lab gave its [bids] metadata (without it, one per key left out).

The box's timeline (``SimulatedStimulator.timeline``) is the box's record, not ours:
what it stimulated when, from the commands it received.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Static

from psychotact.cli import main
from psychotact.config import Settings
from psychotact.files.protocols import protocol_for
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import PhaseId
from psychotact.model.trial_log import time_text
from psychotact.session.log import read_rows
from psychotact.session.plan import ON_TIME_TOLERANCE_S, on_span, pads_plan, restrict
from psychotact.session.rows import TrialRow
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.session.stimulus import Window
from psychotact.stim.events import read_stim_events
from psychotact.stim.simulator import TimelineEntry
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.home import HomeScreen
from psychotact.tui.screens.live import LiveScreen
from psychotact.tui.screens.not_ready import NotReadyScreen
from psychotact.tui.screens.session import SessionScreen
from tests.analysis.test_bids_validator import (
    MISSING_LAB_METADATA,
    _deno_validator,
    deno_warnings,
    lab_settings,
)
from tests.calibration.small_subject import make_subject
from tests.session.calibrated import CATHODES, calibrated_subject
from tests.tui.app_steps import (
    calibrate_a_little,
    console_pulses,
    present_until_answerable,
    sim_box,
)
from tests.tui.session_app import new_subject, shown_text, written
from tests.waiting import press_now, until

FD = protocol_for("FD")
UNCALIBRATED = (3, 17, 19)  # B: a pad of middle, ring and little without an amplitude
MARKED = "marked invalid by the experimenter"
REPLY_S = 0.5  # a reply's travel from the box to the row, on a loaded machine
GRID_S = 0.5e-4  # the trial log's times are rounded to 0.1 ms


@dataclass
class Session:
    """What a session left, and its window on the box's clock."""

    subject: str
    tsv: Path
    sidecar: Path
    events: Path
    since: float
    until: float
    to_session: Callable[[float], float]  # the driver's clock -> the session's


def _bursts(entries: list[TimelineEntry]) -> list[list[TimelineEntry]]:
    """The box's stimulations: each a run of states with pads, up to (and with) the all-off
    state that ends it."""
    out: list[list[TimelineEntry]] = []
    run: list[TimelineEntry] = []
    for e in entries:
        if e.pads:
            run.append(e)
        elif run:
            out.append([*run, e])
            run = []
    if run:
        out.append(run)
    return out


async def _live_view(pilot, app: PsychotactApp, group: str) -> None:
    """The live view on the simulated hand (the subject in force): one touch of an FD
    group drives its pads."""
    await press_now(pilot, "l")
    assert await until(pilot, lambda: isinstance(app.screen, LiveScreen))
    live = app.screen
    assert isinstance(live, LiveScreen)
    assert await until(pilot, lambda: live.live.status().phase == "detect")
    assert await until(pilot, lambda: live.stim is not None and live.live.loop is not None)
    box, before = sim_box(app), len(sim_box(app).timeline)
    await press_now(pilot, group)  # a 1.1 s touch
    assert await until(pilot, lambda: any(e.pads for e in box.timeline[before:])), live.note
    assert await until(pilot, lambda: not box.stimulating())
    await press_now(pilot, "escape")
    assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))


async def _answer(pilot, screen: SessionScreen) -> None:
    """Space (again after a trial a loaded machine held up: its row is judged too), then
    the right answer."""
    await present_until_answerable(pilot, screen)
    stimulus = screen.runner.stimulus
    assert stimulus is not None
    await press_now(pilot, FD.stim_class(stimulus).key)  # the right answer
    assert await until(pilot, lambda: screen.runner.stage == Stage.ANSWERED)


async def _leave(pilot, app: PsychotactApp, screen: SessionScreen) -> Session:
    assert screen.prepared is not None and screen.recording is not None
    assert screen.deliverer is not None
    await written(pilot, screen)
    events = screen.recording.events
    to_session = events.to_session  # the driver's clock -> the session's
    paths = screen.prepared.paths
    while screen in app.screen_stack:  # abort (when under way), then leave
        await press_now(pilot, "escape")
        await pilot.pause(0.05)
    assert await until(pilot, lambda: not app.stimulators.releases.pending)
    assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))
    assert events.since is not None and events.until is not None
    return Session(
        paths.subject,
        paths.tsv,
        paths.sidecar,
        events.path,
        events.since,
        events.until,
        to_session,
    )


def _request(subject: str, **kw) -> Request:
    return Request(
        subject=subject,
        task="FD",
        phases=(PhaseId.VALIDATION,),
        source="pads",
        seed=4,
        repetitions=1,
        **kw,
    )


async def _session_on_a_partial_calibration(pilot, app: PsychotactApp) -> Session:
    """B: the calibration in force leaves pads without a working amplitude: the screen
    asks, Run anyway. Two answered trials, one marked invalid (x) after its answer, one
    stopped by F12 during its stimulus (then rearmed), one more answered."""
    screen = SessionScreen(app, _request("B"), speed=1.0)
    app.push_screen(screen)
    assert await until(pilot, lambda: isinstance(app.screen, NotReadyScreen))
    assert await until(pilot, lambda: bool(app.screen.query("#not-ready-run")))
    await pilot.pause()
    assert await pilot.click("#not-ready-run")
    assert await until(pilot, lambda: screen.deliverer is not None), (
        app.screen,
        [str(w.render()) for w in app.screen.query(Static)],
        screen.error,
    )
    await press_now(pilot, "enter")  # leave the introduction
    assert screen.stim is app.stimulators.driver  # the app's stimulator, claimed
    await _answer(pilot, screen)
    await _answer(pilot, screen)
    await press_now(pilot, "x")
    assert await until(pilot, lambda: screen.runner.rows[-1].invalid_reason == MARKED)
    await press_now(pilot, "space")
    assert await until(pilot, lambda: bool(screen.stim.state.active)), shown_text(screen)
    await press_now(pilot, "f12")
    assert await until(pilot, lambda: screen.runner.stage != Stage.DELIVERING)
    assert await until(pilot, lambda: not sim_box(app).stimulating())
    await press_now(pilot, "a")
    assert await until(pilot, lambda: not screen.stim.state.stopped), shown_text(screen)
    # the cut trial has its row; the next one waits
    assert await until(pilot, lambda: screen.runner.stage == Stage.READY), shown_text(screen)
    await _answer(pilot, screen)
    return await _leave(pilot, app, screen)


class HeldUp:
    """The session's process held up before it switches a stimulus off (once, when
    armed), as a frozen or starved process is: the box stimulates that much longer."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, seconds: float) -> None:
        self.armed = False
        self.seconds = seconds
        original = Window.set_active

        def set_active(window: Window, pads: Mapping[int, Any], width_us: int | None = None) -> int:
            off = not any(getattr(d, "amp_ma", d) > 0 for d in pads.values())
            if off and self.armed:
                self.armed = False
                time.sleep(self.seconds)  # the held-up process: real time, on purpose
            return original(window, pads, width_us)

        monkeypatch.setattr(Window, "set_active", set_active)


async def _session_aborted(pilot, app: PsychotactApp, held: HeldUp) -> Session:
    """C: no calibration, a rehearsal amplitude. A trial whose stimulus the held-up
    process switched off late; two answered trials; then aborted."""
    screen = SessionScreen(app, _request("C", amplitude_ma=1.5), speed=1.0)
    app.push_screen(screen)
    assert await until(pilot, lambda: screen.deliverer is not None), shown_text(screen)
    await press_now(pilot, "enter")
    held.armed = True
    await press_now(pilot, "space")
    assert await until(pilot, lambda: bool(screen.runner.rows)), shown_text(screen)
    assert not held.armed and "held up" in (screen.runner.rows[-1].invalid_reason or "")
    await _answer(pilot, screen)
    await _answer(pilot, screen)
    return await _leave(pilot, app, screen)


def _judge_rows(session: Session, timeline: list[TimelineEntry], store: SubjectStore) -> None:
    """Every row's ``valid`` against the box's timeline, and every stimulation the box ran
    in the session's window is a row's."""
    rows, _ = read_rows(session.tsv)
    assert rows, session.tsv
    sidecar = json.loads(session.sidecar.read_text(encoding="utf-8"))["psychotact"]
    amps = {int(p): a for p, a in sidecar["AmplitudesMA"].items()}  # what the session used
    mapping = store.mapping(session.subject)
    to_session = session.to_session
    inside = [e for e in timeline if session.since <= e.t <= session.until]
    bursts = _bursts(inside)
    claimed: set[int] = set()
    for row in rows:
        mine = _burst_of(row, bursts, to_session)
        plan = restrict(pads_plan(FD.stim_class(row.stimulus), mapping), frozenset(amps))
        if mine is None:
            assert not row.valid and row.invalid_reason, row  # nothing ran: never valid
            continue
        assert mine not in claimed, ("two rows for one stimulation", row)
        claimed.add(mine)
        ran = bursts[mine]
        pads = frozenset().union(*(e.pads for e in ran))
        levels = {p: a for e in ran for p, a in e.pads.items()}
        on_s = ran[-1].t - ran[0].t if not ran[-1].pads else None
        as_planned = (
            pads == plan.pads
            and all(abs(levels[p] - amps[p]) < 0.051 for p in pads)
            and on_s is not None
            and abs(on_s - on_span(plan.changes)) <= ON_TIME_TOLERANCE_S
        )
        if row.valid:
            assert as_planned, (row, sorted(pads), sorted(plan.pads), on_s, levels)
            assert row.pads_delivered != "n/a"
        else:
            assert row.invalid_reason, row
            experimenter = row.invalid_reason == MARKED
            stopped = row.interrupted and row.invalid_reason.startswith(
                ("stimulus stopped", "session aborted")
            )
            assert experimenter or stopped or not as_planned, row
    unclaimed = [bursts[i] for i in range(len(bursts)) if i not in claimed]
    assert not unclaimed, ("the box stimulated in the session, no row says so", unclaimed)


def _burst_of(
    row: TrialRow, bursts: list[list[TimelineEntry]], to_session: Callable[[float], float]
) -> int | None:
    """The box's stimulation a row's onset and offset span (the row's times are when the
    box acknowledged; the box's own, a reply's travel earlier): of those that started in
    that travel, the latest (a stimulation F12 cut short can start within REPLY_S of the
    next trial's; the row's times are on the trial log's 0.1 ms grid)."""
    if row.onset is None or row.offset is None:
        return None
    found = None
    for i, run in enumerate(bursts):
        start = to_session(run[0].t)
        if row.onset - REPLY_S <= start <= row.onset + GRID_S and start < row.offset:
            found = i
    return found


def _judge_events(session: Session, timeline: list[TimelineEntry]) -> None:
    rows = read_stim_events(session.events)
    assert rows, session.events
    assert all(r.onset >= 0 for r in rows), [r.onset for r in rows]
    ran = [e for e in timeline if session.since <= e.t <= session.until and e.pads]
    # exactly what the box ran in the session's window, in order, nothing else
    assert [(r.pads, r.amplitudes) for r in rows] == [
        (tuple(sorted(e.pads)), tuple(e.pads[p] for p in sorted(e.pads))) for e in ran
    ]
    to_session = session.to_session
    for row, entry in zip(rows, ran, strict=True):
        # acknowledged once the box ran it, a reply's travel later (an F12 stop goes out
        # without waiting for that reply: the box may have changed again meanwhile)
        # (on the files' grid: rounding keeps the order)
        lo, hi = (float(time_text(to_session(entry.t) + d)) for d in (0.0, REPLY_S))
        assert lo <= row.onset + 1e-6 and row.onset <= hi + 1e-6, row


def _validate(root: Path, out: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the lab's [bids] table, the validator warns of nothing; without it, of exactly
    the keys the lab left out (tests/analysis/test_bids_validator.py says why each)."""
    for lab in (True, False):
        if lab:
            lab_settings(out.parent, monkeypatch)
        else:
            monkeypatch.setenv("PSYCHOTACT_CONFIG", str(out.parent / "none.toml"))
        authors = [] if lab else ["--author", "A. Experimenter", "--author", "B. Analyst"]
        target = out.with_name(f"{out.name}-{'lab' if lab else 'defaults'}")
        assert main(["export", "bids", str(root), "--out", str(target), *authors]) == 0
        done = subprocess.run(
            [str(_deno_validator()), str(target), "--json"],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        report = json.loads(done.stdout)
        errors = [i for i in report["issues"]["issues"] if i["severity"] == "error"]
        assert errors == []
        assert done.returncode == 0
        expected = set() if lab else set(MISSING_LAB_METADATA.values())
        assert deno_warnings(report) == expected, report["issues"]["issues"]
        assert sorted(report["summary"]["subjects"]) == ["B", "C"]


async def test_one_app_every_file_says_what_the_box_ran(
    data_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    make_subject(data_dir, "A")  # the small set-up: quick calibration steps
    calibrated_subject(data_dir, "B", {p: 2.0 for p in CATHODES if p not in UNCALIBRATED})
    new_subject("C")
    # the watchdog is not what is tested here: a loaded machine may stall the UI loop
    app = PsychotactApp(Settings(data_dir=data_dir, watchdog_s=30.0))
    async with app.run_test(size=(160, 50)) as pilot:
        assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))
        await calibrate_a_little(pilot, app, "A")
        await console_pulses(pilot, app, [1, 2])  # A is the subject in force: its pads
        await _live_view(pilot, app, "1")  # A's thumb: its set-up's only sensors, 1 mA
        b = await _session_on_a_partial_calibration(pilot, app)
        await calibrate_a_little(pilot, app, "A")
        await console_pulses(pilot, app, [5])
        c = await _session_aborted(pilot, app, HeldUp(monkeypatch, 0.6))
        await _live_view(pilot, app, "1")
        timeline = list(sim_box(app).timeline)
        assert sim_box(app).violations == []
    store = SubjectStore(data_dir)
    for session in (b, c):
        _judge_rows(session, timeline, store)
        _judge_events(session, timeline)
    b_rows, _ = read_rows(b.tsv)
    reasons = [r.invalid_reason for r in b_rows if not r.valid]
    assert MARKED in reasons and any(r and "emergency" in r.lower() for r in reasons), reasons
    # a valid row of a class the calibration leaves a pad of: its pads with an amplitude
    assert any(r.valid and r.pads_missing for r in b_rows), b_rows
    others = [e for e in timeline if e.pads and not any(s.since <= e.t <= s.until for s in (b, c))]
    assert others  # the calibrations', the console's and the live view's: in no file
    _validate(data_dir, tmp_path / "bids", monkeypatch)
