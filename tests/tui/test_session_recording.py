"""The session screen records as a headless session does (issue 15 point 2)."""

from __future__ import annotations

from pathlib import Path

from textual.pilot import Pilot

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.eskin.physio import read_physio
from psychotact.model.protocol import PhaseId
from psychotact.session.log import read_rows
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.stim.events import read_stim_events
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import not_held_up, present_until_answerable
from tests.waiting import until


async def test_a_sim_hand_session_in_the_app_records_physio_and_stimulation(
    data_dir: Path,
) -> None:
    assert main(["subject", "new", "T1"]) == 0
    req = Request(
        subject="T1",
        task="FD",
        phases=(PhaseId.VALIDATION,),
        source="sim-hand",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req, speed=20))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        await pilot.press("enter")  # leave the introduction
        assert screen.runner.stage == Stage.READY
        paths = screen.prepared.paths
        for _ in range(2):  # (again after a trial a loaded machine held up)
            await present_until_answerable(pilot, screen, press=Pilot.press)
            await pilot.press("1")
    rows, _ = read_rows(paths.tsv)
    assert len(not_held_up(rows)) == 2
    physio = read_physio(paths.physio(1))
    assert physio.complete and physio.volts.shape[1] == 64
    events = read_stim_events(paths.events)
    assert events and all(rows[0].onset - 1e-4 <= e.onset for e in events)  # the log: 0.1 ms
    # on the trial log's clock: the signal from the presentation's start, the row's onset
    # where the box acknowledged its first state (the events file's first row)
    assert physio.start < rows[0].onset and abs(events[0].onset - rows[0].onset) < 1e-3
