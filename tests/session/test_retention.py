"""What a finished session leaves behind: its rows, never its devices.

A caller keeps the outcomes (the soak bench, a rehearsal script, the app's results):
whatever an outcome holds stays alive as long as it does, so N sessions run one after
the other must not keep N stimulators, simulated boxes, hands and detectors."""

from __future__ import annotations

import gc
from pathlib import Path

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.eskin.detector import ContactDetector
from psychotact.session.devices import SessionDevices
from psychotact.session.headless import Outcome, run_headless
from psychotact.session.setup import Request
from psychotact.stim.acks import AckLog
from psychotact.stim.simulator import SimulatedStimulator

SESSION_PARTS = (SessionDevices, SimulatedStimulator, AckLog, ContactDetector)


def alive(kind: type) -> int:
    return sum(isinstance(o, kind) for o in gc.get_objects())


def test_finished_sessions_keep_none_of_their_devices(data_dir: Path) -> None:
    assert main(["subject", "new", "R1"]) == 0
    settings = load_settings()
    gc.collect()
    before = {kind.__name__: alive(kind) for kind in SESSION_PARTS}  # other tests' leftovers
    outcomes: list[Outcome] = []
    for n in range(3):
        request = Request(
            subject="R1",
            task="FD",
            observer=f"sim:{n}",
            seed=n,
            amplitude_ma=2.0,
            repetitions=1,
            accelerated=True,
        )
        outcomes.append(run_headless(request, settings, speed=0, say=lambda _line: None))
    gc.collect()
    assert all(o.status == "complete" and o.prepared.runner.rows for o in outcomes)
    assert {kind.__name__: alive(kind) for kind in SESSION_PARTS} == before
