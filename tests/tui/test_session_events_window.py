"""In the app a session's events file holds its own stimulation only: what the box
acknowledged between the session's start and its end, onsets from 0, never what the
app's stimulator ran before (a calibration, the console, another subject's session) or
after. Judged against the simulated box's own timeline."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from psychotact.config import Settings, load_settings
from psychotact.model.protocol import PhaseId
from psychotact.model.trial_log import time_text
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.stim.events import read_stim_events
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.home import HomeScreen
from psychotact.tui.screens.session import SessionScreen
from tests.calibration.small_subject import make_subject
from tests.tui.app_steps import (
    calibrate_a_little,
    console_pulses,
    present_until_answerable,
    sim_box,
)
from tests.tui.session_app import new_subject
from tests.waiting import press_now, until


@dataclass
class Window:
    """A session's events file and its window on the driver's clock."""

    path: Path
    since: float
    until: float
    to_session: Any


async def _session(pilot, app: PsychotactApp, subject: str, trials: int) -> Window:
    request = Request(
        subject=subject,
        task="FD",
        phases=(PhaseId.VALIDATION,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    screen = SessionScreen(app, request, speed=1.0)
    app.push_screen(screen)
    assert await until(pilot, lambda: screen.deliverer is not None)
    await press_now(pilot, "enter")  # leave the introduction
    assert screen.stim is app.stimulators.driver  # the app's stimulator, claimed
    for _ in range(trials):
        await present_until_answerable(pilot, screen)
        await press_now(pilot, "1")
        assert await until(pilot, lambda: screen.runner.stage == Stage.ANSWERED)
    recording = screen.recording
    assert recording is not None
    events = recording.events
    while screen in app.screen_stack:  # abort, then leave
        await press_now(pilot, "escape")
        await pilot.pause(0.05)
    assert await until(pilot, lambda: not app.stimulators.releases.pending)
    assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))
    assert events.since is not None and events.until is not None
    return Window(events.path, events.since, events.until, events.to_session)


async def test_each_sessions_events_file_holds_its_own_stimulation_only(data_dir: Path) -> None:
    """Issue 24, item 2: a session's events file in the app started at the stimulator's
    connection: sub-07's FD file held its own calibration pulses and sub-08's whole
    calibration, every onset negative."""
    make_subject(data_dir, "E2")  # the small set-up: a quick calibration, no FD session
    new_subject("E1")  # the default mapping: FD has pads for every class
    new_subject("E4")
    app = PsychotactApp(Settings(data_dir=data_dir, watchdog_s=30.0))
    async with app.run_test(size=(160, 50)) as pilot:
        assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))
        await calibrate_a_little(pilot, app, "E2")  # another subject's
        await console_pulses(pilot, app, [9, 10])
        first = await _session(pilot, app, "E1", trials=2)
        await calibrate_a_little(pilot, app, "E4")  # the next session's subject's own
        await console_pulses(pilot, app, [11])
        second = await _session(pilot, app, "E4", trials=2)
        await console_pulses(pilot, app, [12])
        timeline = list(sim_box(app).timeline)
    assert first.path != second.path
    for window in (first, second):
        rows = read_stim_events(window.path)
        assert rows, window.path
        assert all(r.onset >= 0 for r in rows), [r.onset for r in rows]
        ran = [e for e in timeline if window.since <= e.t <= window.until and e.pads]
        # exactly what the box ran in the session's window, in order, nothing else
        assert [(r.pads, r.amplitudes) for r in rows] == [
            (tuple(sorted(e.pads)), tuple(e.pads[p] for p in sorted(e.pads))) for e in ran
        ]
        for row, entry in zip(rows, ran, strict=True):
            # acknowledged after the box ran it, before the box's next change (the writer
            # sends nothing before the reply)
            after = next((e.t for e in timeline if e.t > entry.t), window.until)
            # (on the files' grid: rounding keeps the order)
            lo, hi = (float(time_text(window.to_session(t))) for t in (entry.t, after))
            assert lo <= row.onset + 1e-6 and row.onset <= hi + 1e-6, row
    others = [
        e
        for e in timeline
        if e.pads and not any(w.since <= e.t <= w.until for w in (first, second))
    ]
    assert others  # the calibrations' and the console's, in none of the files


async def test_what_runs_while_a_session_is_still_closing_is_not_the_sessions(
    data_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The session ends as its screen goes, not when its closing (on a thread of its own)
    has ended: the console's pulse meanwhile is neither in its events file nor in its LSL
    stimulation stream."""
    from psychotact.lsl import outlets
    from psychotact.session import lsl as session_lsl
    from tests.lsl.fakelsl import FakeLsl
    from tests.tui.held import Held

    (tmp_path / "settings.toml").write_text("[lsl]\nenabled = true\n", encoding="utf-8")
    fake = FakeLsl("ok")
    monkeypatch.setattr(outlets, "load_pylsl", lambda: fake.module)
    monkeypatch.setattr(session_lsl, "load_pylsl", lambda: fake.module)
    monkeypatch.setattr(outlets, "LINGER_S", 0.0)
    new_subject("E3")
    app = PsychotactApp(load_settings().model_copy(update={"watchdog_s": 30.0}))
    async with app.run_test(size=(160, 50)) as pilot:
        assert await until(pilot, lambda: isinstance(app.screen, HomeScreen))
        request = Request(
            subject="E3",
            task="FD",
            phases=(PhaseId.VALIDATION,),
            source="pads",
            amplitude_ma=1.5,
            seed=4,
            repetitions=1,
        )
        screen = SessionScreen(app, request, speed=1.0)
        app.push_screen(screen)
        assert await until(pilot, lambda: screen.deliverer is not None and screen.lsl is not None)
        await press_now(pilot, "enter")
        await present_until_answerable(pilot, screen)
        await press_now(pilot, "1")
        assert screen.devices is not None and screen.recording is not None
        path = screen.recording.events.path
        held = Held(monkeypatch, screen.devices.source, "close")  # the closing waits here
        try:
            while screen in app.screen_stack:  # abort, then leave
                await press_now(pilot, "escape")
                await pilot.pause(0.05)
            assert await until(pilot, lambda: held.waiting == 1)
            await console_pulses(pilot, app, [20])  # while the session is still closing
        finally:
            held.release.set()
        assert await until(pilot, lambda: not app.stimulators.releases.pending)
    rows = read_stim_events(path)
    assert rows and all(20 not in r.pads for r in rows), rows
    stim = [d for name, d, _ in list(fake.pushed) if name == "psychotact-stim"]
    assert any(1.5 in d for d in stim)  # the session's own stimulation was streamed
    assert all(d[20 - 1] == 0.0 for d in stim), "the console's pulse was streamed"
