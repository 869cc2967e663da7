"""kill -9 a headless session at random points, resume, and lose or duplicate nothing."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from psychotact.cli import main
from tests.session.contract import check_session_files

SUBJECT = "K1"


def _command(*extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "psychotact",
        "session",
        "--subject",
        SUBJECT,
        "--task",
        "PD",
        "--observer",
        "sim:4",
        "--amplitude",
        "2.0",
        "--speed",
        "40",
        *extra,
    ]


def _rows(tsv: Path) -> int:
    try:
        return max(0, tsv.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return -1


def test_kill_9_at_random_points_then_resume(data_dir: Path) -> None:
    assert main(["subject", "new", SUBJECT]) == 0
    tsv = data_dir / f"sub-{SUBJECT}" / "ses-01" / "beh" / f"sub-{SUBJECT}_ses-01_task-PD_beh.tsv"
    rng = random.Random(2026)
    total = 45
    targets = sorted(rng.sample(range(0, total - 3), 3))
    kills = 0
    args = _command("--seed", "11")
    for target in targets:
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 60
        while _rows(tsv) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.002)
        time.sleep(rng.uniform(0.0, 0.05))  # anywhere inside the next trial
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        args = _command("--resume")
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stdout

    rows, sidecar = check_session_files(data_dir / f"sub-{SUBJECT}", SUBJECT, 1, "PD")
    prov = sidecar["psychotact"]
    assert prov["Status"] == "complete"
    # every completed trial exactly once, in schedule order (checked above), nothing lost
    assert len(rows) == total
    keys = [(r["phase"], r["trial"]) for r in rows]
    assert len(set(keys)) == len(keys)
    # every interruption recorded; a trial that was under way is marked and was repeated
    interruptions = prov["Interruptions"]
    assert len(interruptions) == kills
    for i in interruptions:
        assert i["kind"] == "crash" and i["resumed_at"]
        if i["during_trial"]:
            row = next(r for r in rows if (r["phase"], int(r["trial"])) == (i["phase"], i["trial"]))
            assert row["interrupted"] == "1"
    assert sum(r["interrupted"] == "1" for r in rows) == sum(
        i["during_trial"] for i in interruptions
    )
    # the times never go backwards across resumes
    onsets = [float(r["onset"]) for r in rows]
    assert onsets == sorted(onsets)
