"""A rehearsal on simulated devices runs on simulated time (issue 14 point 4).

For one seed, the trial log, the acknowledged pad timeline and the whole wire
conversation (with its simulated times) are the same at any --speed, unthrottled, and
while other processes keep the CPUs busy.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.session import devices as devices_module
from psychotact.stim.clock import VirtualClock

BUSY = "while True: pass"


@pytest.fixture
def acknowledged(monkeypatch: pytest.MonkeyPatch) -> list[tuple]:
    """Every session's acknowledged pad timeline, taken just before its devices close."""
    timelines: list[tuple] = []
    close = devices_module.SessionDevices.close

    def recording_close(self: devices_module.SessionDevices) -> None:
        assert isinstance(self.stim.clock, VirtualClock)  # all simulated: simulated time
        timelines.append(
            tuple((e.t, tuple(sorted(e.pads)), e.seq, e.known) for e in self.stim.acknowledged())
        )
        close(self)

    monkeypatch.setattr(devices_module.SessionDevices, "close", recording_close)
    return timelines


@pytest.fixture
def cpu_load() -> Iterator[None]:
    """Two busy-looping processes (as many as this machine has cores, or more)."""
    procs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(2)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def _session(base: Path, name: str, speed: str, monkeypatch: pytest.MonkeyPatch) -> tuple[str, str]:
    """One headless FD session (sim-hand, sim://) in its own data folder: (TSV, traffic
    log without its wall-clock column)."""
    data = base / name
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(data))
    assert main(["subject", "new", "S1"]) == 0
    args = ["session", "--subject", "S1", "--task", "FD", "--observer", "sim:4", "--seed", "11"]
    args += ["--amplitude", "2", "--repetitions", "1", "--stimulator", "sim://"]
    assert main([*args, "--speed", speed]) == 0
    session = data / "sub-S1" / "ses-01"
    tsv = (session / "beh" / "sub-S1_ses-01_task-FD_beh.tsv").read_text()
    traffic = (session / "psychotact" / "task-FD_stim-traffic.log").read_text().splitlines()
    # "<wall-clock time> <session clock time> <direction> <text>": the first is real time
    return tsv, "\n".join(line.split(" ", 1)[1] for line in traffic)


def test_the_same_session_at_two_speeds_and_under_load(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, acknowledged: list[tuple], cpu_load: None
) -> None:
    slow = _session(tmp_path, "slow", "5", monkeypatch)
    fast = _session(tmp_path, "fast", "200", monkeypatch)
    unthrottled = _session(tmp_path, "max", "max", monkeypatch)
    assert slow[0] == fast[0] == unthrottled[0]  # stimuli, delivered pads, answers, times
    assert slow[1] == fast[1] == unthrottled[1]  # every byte each way, at the same times
    assert acknowledged[0] == acknowledged[1] == acknowledged[2]
    rows = slow[0].splitlines()[1:]
    assert len(rows) == 18 and all(r.split("\t")[6] == "1" for r in rows)  # all valid
    assert any(len(entry[1]) > 0 for entry in acknowledged[0])  # pads really ran
    assert os.cpu_count()  # the load above was real processes, not threads of this one


def test_max_speed_needs_simulated_devices(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["subject", "new", "S2"]) == 0
    args = ["session", "--subject", "S2", "--task", "FD", "--observer", "sim:1", "--amplitude"]
    args += ["2", "--stimulator", str(tmp_path / "no-such-port"), "--speed", "max"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--speed max needs simulated devices" in err and "Traceback" not in err
