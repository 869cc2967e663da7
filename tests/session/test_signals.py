"""SIGTERM or Ctrl-C during a headless session: stimulation stops, the session stays resumable."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from psychotact.cli import main


def test_sigterm_mid_trial_stops_the_stimulator(data_dir: Path, tmp_path: Path) -> None:
    assert main(["subject", "new", "G1"]) == 0
    device_log = tmp_path / "device.log"
    sim = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "psychotact",
            "sim",
            "stimulator",
            "--pty",
            "--heartbeat-s",
            "0",
            "--log",
            str(device_log),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = sim.stdout.readline().strip() if sim.stdout else ""
        session = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "psychotact",
                "session",
                "--subject",
                "G1",
                "--task",
                "FD",
                "--observer",
                "sim:1",
                "--amplitude",
                "1.5",
                "--source",
                "pads",
                "--stimulator",
                port,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        journal = data_dir / "sub-G1" / "ses-01" / "psychotact" / "task-FD_journal.jsonl"
        deadline = time.monotonic() + 30
        on = False
        while time.monotonic() < deadline and not on:  # until the device is stimulating
            time.sleep(0.02)
            text = device_log.read_text() if device_log.exists() else ""
            on = "stim on" in text and journal.exists() and '"deliver"' in journal.read_text()
        assert on, session.stderr.read() if session.poll() is not None and session.stderr else ""
        time.sleep(0.3)  # inside the 1.1 s touch
        session.send_signal(signal.SIGTERM)
        _, err = session.communicate(timeout=20)
        assert session.returncode == 128 + signal.SIGTERM, err
        time.sleep(0.3)
        lines = device_log.read_text().splitlines()
        last_stim = max(i for i, line in enumerate(lines) if "velec" in line and "*amp" in line)
        assert any("stim off" in line for line in lines[last_stim:]), lines[-10:]
        prov = json.loads(
            (data_dir / "sub-G1" / "ses-01" / "beh" / "sub-G1_ses-01_task-FD_beh.json").read_text()
        )["psychotact"]
        assert prov["Status"] == "running"  # interrupted: --resume continues it
    finally:
        sim.send_signal(signal.SIGTERM)
        _, sim_err = sim.communicate(timeout=10)
    assert " 0 safety violations" in sim_err
