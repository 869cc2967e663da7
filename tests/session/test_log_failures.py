"""A session that can no longer write its files stops stimulation and says so in one line."""

from __future__ import annotations

import errno
import os
import signal
from collections.abc import Callable
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.session.log import read_rows
from tests.session.boxwatch import watch_box

SUBJECT = "W1"
ARGS = [
    "session",
    "--subject",
    SUBJECT,
    "--task",
    "FD",
    "--observer",
    "sim:1",
    "--amplitude",
    "2",
    "--source",
    "pads",
    "--phases",
    "fam,sup",
    "--repetitions",
    "1",
    "--speed",
    "20",
    "--seed",
    "3",
]


def _fail_writes_of(
    monkeypatch: pytest.MonkeyPatch, suffix: str, after: int, code: int
) -> Callable[[int], None]:
    """fsync of the file ending in ``suffix`` fails (``code``) after ``after`` good ones.

    Injected at the OS boundary, so it hits any way of writing the file."""
    original = os.fsync
    seen = {"n": 0}

    def fsync(fd: int) -> None:
        if os.readlink(f"/proc/self/fd/{fd}").endswith(suffix):
            seen["n"] += 1
            if seen["n"] > after:
                raise OSError(code, os.strerror(code))
        original(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return original


@pytest.mark.parametrize(
    ("suffix", "after", "code"),
    [
        ("_beh.tsv", 4, errno.ENOSPC),  # the header and three rows, then the disk is full
        ("_journal.jsonl", 9, errno.EFBIG),  # a file-size limit, mid-session
    ],
)
def test_a_log_that_cannot_be_written_stops_the_session_in_one_line(
    data_dir: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    suffix: str,
    after: int,
    code: int,
) -> None:
    assert main(["subject", "new", SUBJECT]) == 0
    box = watch_box(monkeypatch)
    fsync = _fail_writes_of(monkeypatch, suffix, after, code)
    capsys.readouterr()
    rc = main(ARGS)
    err = capsys.readouterr().err
    assert rc not in (0, 2), err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert suffix in lines[0] and errno.errorcode[code] in lines[0]
    assert box.acknowledged_on() and box.ended_off, box.at_close
    tsv = next((data_dir / f"sub-{SUBJECT}").glob("ses-01/beh/*_beh.tsv"))
    rows, _ = read_rows(tsv)
    assert rows and [r.trial for r in rows] == list(range(1, len(rows) + 1))

    monkeypatch.setattr(os, "fsync", fsync)  # room again: the session resumes with what was kept
    assert main([*ARGS[:-6], "--resume", "--speed", "20"]) == 0
    after_resume, _ = read_rows(tsv)
    assert after_resume[: len(rows)] == rows


@pytest.mark.parametrize("after", [0, 2])  # the first flush, or mid-session
def test_a_full_disk_under_the_e_skin_recording_stops_the_session_in_one_line(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], after: int
) -> None:
    """The simulated hand's physio recording is a session file too: a full disk there (its
    close fails as well) stops stimulation and is one line, never a traceback; the rows
    written before are kept and the session resumes (a new physio run)."""
    assert main(["subject", "new", SUBJECT]) == 0
    box = watch_box(monkeypatch)
    fsync = _fail_writes_of(monkeypatch, "_physio.tsv.gz", after, errno.ENOSPC)
    args = [a if a != "pads" else "sim-hand" for a in ARGS]
    capsys.readouterr()
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "_physio.tsv.gz" in lines[0] and "ENOSPC" in lines[0], err
    assert box.acknowledged_on() and box.ended_off, box.at_close
    tsv = next((data_dir / f"sub-{SUBJECT}").glob("ses-01/beh/*_beh.tsv"))
    rows, _ = read_rows(tsv)
    assert rows and [r.trial for r in rows] == list(range(1, len(rows) + 1))

    monkeypatch.setattr(os, "fsync", fsync)  # room again
    assert main([*args[:-6], "--resume", "--speed", "20"]) == 0, capsys.readouterr().err
    after_resume, _ = read_rows(tsv)
    assert after_resume[: len(rows)] == rows


def test_a_sidecar_that_cannot_be_written_stops_the_session(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The sidecar is rewritten (atomically) at the end; a full disk there is one line too."""
    from psychotact.session import sidecar

    assert main(["subject", "new", SUBJECT]) == 0
    box = watch_box(monkeypatch)
    original = sidecar.write_sidecar
    calls = {"n": 0}

    def write_sidecar(*args: object) -> None:
        calls["n"] += 1
        if calls["n"] > 3:  # start, the clock's sync, the stimulator's identity pass; not the end
            raise OSError(errno.ENOSPC, "No space left on device")
        original(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(sidecar, "write_sidecar", write_sidecar)
    from psychotact.session import recorder

    monkeypatch.setattr(recorder, "write_sidecar", write_sidecar)
    capsys.readouterr()
    rc = main(ARGS)
    err = capsys.readouterr().err
    assert rc not in (0, 2) and len(err.strip().splitlines()) == 1, err
    assert "_beh.json" in err and "ENOSPC" in err
    assert box.ended_off


@pytest.mark.parametrize("after", [2, 3, 5])  # header + 1, 2 or 4 rows reached the disk
def test_a_signal_right_after_a_row_reached_the_disk_does_not_write_it_twice(
    data_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], after: int
) -> None:
    """SIGTERM between a row's fsync and the log's bookkeeping: the row is on disk once,
    and the session resumes (a duplicate made resume refuse: "trial 1 is out of order")."""
    from psychotact.signals import Interrupted

    assert main(["subject", "new", SUBJECT]) == 0
    box = watch_box(monkeypatch)
    original = os.fsync
    seen = {"n": 0}

    def fsync(fd: int) -> None:
        original(fd)
        if os.readlink(f"/proc/self/fd/{fd}").endswith("_beh.tsv"):
            seen["n"] += 1
            if seen["n"] == after:
                raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(os, "fsync", fsync)
    capsys.readouterr()
    assert main(ARGS) == 143
    assert box.ended_off, box.at_close
    tsv = next((data_dir / f"sub-{SUBJECT}").glob("ses-01/beh/*_beh.tsv"))
    rows, _ = read_rows(tsv)
    keys = [(r.phase, r.trial) for r in rows]
    assert len(keys) == len(set(keys)), keys
    monkeypatch.setattr(os, "fsync", original)
    capsys.readouterr()
    assert main([*ARGS[:-6], "--resume", "--speed", "20"]) == 0, capsys.readouterr().err
    after_resume, _ = read_rows(tsv)
    assert after_resume[: len(rows)] == rows
