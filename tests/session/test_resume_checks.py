"""Resume trusts nothing it reads: the trial log against the journal, the schedule against its hash."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.model.protocol import PhaseId
from psychotact.session.paths import SessionPaths
from psychotact.session.runner import Stage
from psychotact.session.setup import Request, prepare

SUBJECT = "T9"
RESUME = ["session", "--subject", SUBJECT, "--task", "PD", "--resume"]
RESUME += ["--observer", "sim:1", "--speed", "40", "--source", "pads"]


def _interrupted_session(rows: int = 14) -> SessionPaths:
    """A PD session with ``rows`` answered trials whose process then died."""
    assert main(["subject", "new", SUBJECT]) == 0
    p = prepare(Request(subject=SUBJECT, task="PD", amplitude_ma=2.0, seed=1), load_settings())
    r, rec = p.runner, p.recorder
    rec.apply(r.begin())
    for k in range(rows):
        if r.stage == Stage.PHASE_DONE:
            rec.apply(r.begin())
        rec.apply(r.deliver())
        r.delivered(k * 3.0, k * 3.0 + 1.0)
        if r.phase != PhaseId.FAMILIARIZATION:
            rec.apply(r.respond(r.stimulus, k * 3.0 + 1.5))
        rec.apply(r.next())
    p.close()
    return p.paths


def _files(paths: SessionPaths) -> dict[Path, bytes]:
    return {f: f.read_bytes() for f in paths.folder.rglob("*") if f.is_file()}


def _edit_valid(paths: SessionPaths) -> None:
    lines = paths.tsv.read_text().splitlines(keepends=True)
    cells = lines[3].split("\t")
    cells[6] = "X"
    lines[3] = "\t".join(cells)
    paths.tsv.write_text("".join(lines))


def _empty_log(paths: SessionPaths) -> None:
    paths.tsv.write_text(paths.tsv.read_text().splitlines(keepends=True)[0])


def _reorder_schedule(paths: SessionPaths) -> None:
    data = json.loads(paths.schedule.read_text())
    stimuli = data["phases"][2]["stimuli"]
    stimuli[0], stimuli[1] = stimuli[1], stimuli[0]
    paths.schedule.write_text(json.dumps(data, indent=1) + "\n")


def _unknown_class(paths: SessionPaths) -> None:
    """A class the protocol lacks, in a schedule whose recorded hash was updated to match."""
    data = json.loads(paths.schedule.read_text())
    data["phases"][2]["stimuli"][3] = "bogus"
    paths.schedule.write_text(json.dumps(data, indent=1) + "\n")
    side = json.loads(paths.sidecar.read_text())
    side["psychotact"]["ScheduleSHA256"] = hashlib.sha256(paths.schedule.read_bytes()).hexdigest()
    paths.sidecar.write_text(json.dumps(side, indent=2) + "\n")


@pytest.mark.parametrize(
    ("tamper", "where", "says"),
    [
        (_edit_valid, "_beh.tsv:4", "valid is 'X', not 0 or 1"),
        (_empty_log, "_beh.tsv", "it has 0 rows, the journal recorded 14"),
        (_reorder_schedule, "_schedule.json", "the schedule changed since the session started"),
        (_unknown_class, "_schedule.json", "class 'bogus'"),
    ],
)
def test_resume_refuses_what_does_not_add_up(
    data_dir: Path,
    capsys: pytest.CaptureFixture[str],
    tamper: Callable[[SessionPaths], None],
    where: str,
    says: str,
) -> None:
    paths = _interrupted_session()
    tamper(paths)
    before = _files(paths)
    capsys.readouterr()
    assert main(RESUME) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert where in err and says in err, err
    assert "start a new session" in err and "without --resume" in err  # the way out
    assert _files(paths) == before  # refused: nothing written, nothing taken
    # the way out: a new session, the old one untouched
    new = ["session", "--subject", SUBJECT, "--task", "PD", "--observer", "sim:1"]
    assert main([*new, "--speed", "40", "--source", "pads", "--amplitude", "2"]) == 0
    assert (data_dir / f"sub-{SUBJECT}" / "ses-02").is_dir()
    assert _files(paths) == before


def test_a_log_one_row_ahead_of_its_journal_resumes(data_dir: Path) -> None:
    """The process died between writing a row and journaling it: the row stands."""
    paths = _interrupted_session()
    lines = paths.journal.read_text().splitlines(keepends=True)
    last_row = max(i for i, line in enumerate(lines) if '"event": "row"' in line)
    paths.journal.write_text("".join(lines[:last_row]))
    assert main(RESUME) == 0
