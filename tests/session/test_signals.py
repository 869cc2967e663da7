"""SIGTERM or Ctrl-C during a headless session: stimulation stops, the session stays resumable."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

from psychotact.cli import main
from tests.simbox import SimBox
from tests.waiting import wait_for


def test_sigterm_mid_trial_stops_the_stimulator(data_dir: Path, tmp_path: Path) -> None:
    assert main(["subject", "new", "G1"]) == 0
    with SimBox(tmp_path) as box:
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
                box.url,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            journal = data_dir / "sub-G1" / "ses-01" / "psychotact" / "task-FD_journal.jsonl"
            # until the box drives pads of a trial the journal has as delivered
            on = wait_for(
                lambda: (
                    session.poll() is not None
                    or (
                        bool(box.stimulating())
                        and journal.exists()
                        and '"deliver"' in journal.read_text()
                    )
                ),
                60,
            )
            assert on and session.poll() is None, session.communicate()[1]
            session.send_signal(signal.SIGTERM)
            _, err = session.communicate(timeout=60)
        finally:
            if session.poll() is None:
                session.kill()
                session.wait()
        assert session.returncode == 128 + signal.SIGTERM, err
        assert box.stimulating() == {}  # what the box itself is doing now
        heard = box.heard()
        last_stim = max(i for i, line in enumerate(heard) if "velec" in line and "*amp" in line)
        assert "stim off" in heard[last_stim:], heard[-10:]
        prov = json.loads(
            (data_dir / "sub-G1" / "ses-01" / "beh" / "sub-G1_ses-01_task-FD_beh.json").read_text()
        )["psychotact"]
        assert prov["Status"] == "running"  # interrupted: --resume continues it
    assert " 0 safety violations" in box.stderr
