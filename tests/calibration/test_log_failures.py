"""A calibration that can no longer write its journal or file stops stimulation, in one line."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from psychotact.calibration.journal import journal_path, read
from psychotact.cli import main
from tests.calibration.small_subject import make_subject
from tests.session.boxwatch import watch_box

ARGS = ["calibrate", "--subject", "t1", "--observer", "sim:3", "--preset", "fast"]
ARGS += ["--stimulus-ms", "20"]


def _fail_fsync(monkeypatch: pytest.MonkeyPatch, match: str, after: int) -> None:
    original = os.fsync
    seen = {"n": 0}

    def fsync(fd: int) -> None:
        if match in os.readlink(f"/proc/self/fd/{fd}"):
            seen["n"] += 1
            if seen["n"] > after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        original(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.parametrize(("match", "after"), [("in-progress.jsonl", 6), (".calibration.", 0)])
def test_a_full_disk_stops_the_calibration_in_one_line(
    data_dir: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    match: str,
    after: int,
) -> None:
    store = make_subject(data_dir)
    box = watch_box(monkeypatch)
    _fail_fsync(monkeypatch, match, after)
    capsys.readouterr()
    code = main(ARGS)
    err = capsys.readouterr().err
    assert code not in (0, 2), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "ENOSPC" in err and "cannot write" in err
    assert box.acknowledged_on() and box.ended_off, box.at_close
    journal = journal_path(store.folder("t1"))
    _, entries = read(journal)  # what was answered before is kept, resumable
    assert len(entries) >= min(after, 5)
