"""Session files: schedule and sidecar at start, journal, resume facts, session numbering."""

from __future__ import annotations

import json
from collections.abc import Iterator
from datetime import date
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.config import load_settings
from psychotact.errors import InputError
from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId, TaskId
from psychotact.model.trial_log import COLUMN_DESCRIPTIONS, COLUMNS
from psychotact.session.journal import read_journal
from psychotact.session.paths import SessionPaths, session_for_new_run, unfinished_sessions
from psychotact.session.resume import interruption_facts
from psychotact.session.runner import Stage
from psychotact.session.setup import Request, prepare
from psychotact.session.sidecar import column_descriptions


@pytest.fixture
def subject(data_dir: Path) -> str:
    assert main(["subject", "new", "R1"]) == 0
    return "R1"


def _answer_some(prepared, n: int) -> None:
    r, rec = prepared.runner, prepared.recorder
    rec.apply(r.begin())
    for k in range(n):
        if r.stage == Stage.PHASE_DONE:
            rec.apply(r.begin())
        rec.apply(r.deliver())
        r.delivered(k * 3.0, k * 3.0 + 1.0)
        if r.phase == PhaseId.FAMILIARIZATION:
            rec.apply(r.next())
        else:
            rec.apply(r.respond(r.stimulus, k * 3.0 + 1.5))
            rec.apply(r.next())


def test_every_column_is_described() -> None:
    """Once: the sidecar's words are those a log without one gets (model/trial_log.py)."""
    described = column_descriptions(protocol_for("FD"))
    assert tuple(described) == tuple(COLUMN_DESCRIPTIONS) == COLUMNS
    assert set(COLUMN_DESCRIPTIONS["phase"]["Levels"]) == set(PhaseId)  # type: ignore[arg-type]
    assert described["stimulus"]["Levels"]["index"].startswith("Index")
    assert {c: d["Description"] for c, d in described.items()} == {
        c: d["Description"] for c, d in COLUMN_DESCRIPTIONS.items()
    }


def test_no_calibration_and_no_amplitude_refuses(subject: str) -> None:
    with pytest.raises(InputError, match="no calibration"):
        prepare(Request(subject=subject, task="FD"), load_settings())
    with pytest.raises(InputError, match="global cap"):
        prepare(Request(subject=subject, task="FD", amplitude_ma=9.0), load_settings())


def test_start_writes_schedule_and_sidecar_before_any_trial(subject: str, data_dir: Path) -> None:
    p = prepare(Request(subject=subject, task="SiD", amplitude_ma=2.0, seed=9), load_settings())
    try:
        schedule = json.loads(p.paths.schedule.read_text())
        assert schedule["seed"] == 9 and len(schedule["phases"]) == 3
        prov = json.loads(p.paths.sidecar.read_text())["psychotact"]
        assert prov["Status"] == "running" and prov["AmplitudeOverrideMA"] == 2.0
        assert prov["ProtocolSHA256"] and prov["MappingSHA256"] and prov["ScheduleSHA256"]
        assert p.paths.tsv.read_text().startswith("phase\ttrial\tstimulus")
        assert [e["event"] for e in read_journal(p.paths.journal)] == ["start"]
        with pytest.raises(InputError, match="in use by pid"):  # the subject's lock
            prepare(Request(subject=subject, task="FD", amplitude_ma=2.0), load_settings())
    finally:
        p.close()
    with pytest.raises(InputError, match="already has"):
        prepare(Request(subject=subject, task="SiD", amplitude_ma=2.0, session=1), load_settings())


def test_resume_after_a_torn_row_repeats_the_trial_and_records_it(subject: str) -> None:
    settings = load_settings()
    p = prepare(Request(subject=subject, task="PD", amplitude_ma=2.0, seed=1), settings)
    _answer_some(p, 17)  # familiarization (15) and two supervised
    rec = p.recorder
    rec.apply(p.runner.deliver())  # the 18th stimulus is under way ...
    p.close()
    with p.paths.tsv.open("ab") as f:  # ... and a power cut tore a row
        f.write(b"supervised\t3\tclose")
    again = prepare(Request(subject=subject, task="PD", resume=True), settings)
    try:
        assert again.resumed is not None and again.resumed.during_trial
        assert len(again.runner.rows) == 17
        assert (again.runner.phase, again.runner.current.trial) == (PhaseId.SUPERVISED, 3)
        prov = json.loads(again.paths.sidecar.read_text())["psychotact"]
        (i,) = prov["Interruptions"]
        assert (i["phase"], i["trial"], i["during_trial"], i["kind"]) == (
            "supervised",
            3,
            True,
            "crash",
        )
        assert again.source == "sim-hand"
        r = again.runner
        again.recorder.apply(r.deliver())
        r.delivered(100.0, 101.0)
        (eff,) = r.respond(r.stimulus, 101.2)
        assert eff.row.interrupted
    finally:
        again.close()


def test_interrupted_between_trials_is_not_during_a_trial() -> None:
    events = [
        {"event": "deliver", "phase": "validation", "trial": 1, "wall": "a"},
        {"event": "row", "phase": "validation", "trial": 1, "wall": "b"},
    ]
    from psychotact.session.rows import TrialRow

    row = TrialRow(PhaseId.VALIDATION, 1, "soft", "soft", 0.5, True, 0.0, 1.0)
    facts = interruption_facts([row], events, "running")
    assert not facts.during_trial and facts.last_activity == "b" and facts.kind == "crash"
    assert interruption_facts([], events[:1], "aborted").during_trial


def test_nothing_to_resume_is_a_clear_error(subject: str) -> None:
    with pytest.raises(InputError, match="no unfinished FD session"):
        prepare(Request(subject=subject, task="FD", resume=True, amplitude_ma=1.0), load_settings())


def test_sessions_are_numbered_per_subject(tmp_path: Path) -> None:
    folder = tmp_path / "sub-X"
    today = date(2026, 12, 14)
    first = session_for_new_run(folder, "X", TaskId.FD, today)
    assert first.session == 1
    first.schedule.parent.mkdir(parents=True)
    first.schedule.write_text("{}")
    first.sidecar.parent.mkdir(parents=True)
    first.sidecar.write_text(json.dumps({"psychotact": {"StartTime": "2026-12-14T09:00:00+00:00"}}))
    # another task the same day joins the session; the same task again starts a new one
    assert session_for_new_run(folder, "X", TaskId.SiD, today).session == 1
    assert session_for_new_run(folder, "X", TaskId.FD, today).session == 2
    assert session_for_new_run(folder, "X", TaskId.SiD, date(2026, 12, 15)).session == 2
    assert unfinished_sessions(folder, "X", TaskId.FD) == [SessionPaths(folder, "X", 1, TaskId.FD)]


@pytest.fixture
def west_of_greenwich(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The process's local time 8 hours behind UTC (a lab on the US west coast)."""
    import time

    monkeypatch.setenv("TZ", "LAB+08")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


@pytest.mark.usefixtures("west_of_greenwich")
def test_another_task_of_the_sitting_joins_it_on_the_local_calendar(tmp_path: Path) -> None:
    """Issue 31 item 7 ("a subject's first HD went into ses-03"): the sitting's day was
    read off StartTime, which is UTC, and compared with the local date. West of Greenwich
    a sitting begun after 16:00 started "tomorrow", so the next task of the same sitting
    opened a session of its own."""
    folder = tmp_path / "sub-X"
    first = session_for_new_run(folder, "X", TaskId.FD, date(2026, 12, 14))
    first.schedule.parent.mkdir(parents=True)
    first.schedule.write_text("{}")
    first.sidecar.parent.mkdir(parents=True, exist_ok=True)
    # 17:30 on 14 December in the lab, 01:30 on the 15th in UTC
    first.sidecar.write_text(json.dumps({"psychotact": {"StartTime": "2026-12-15T01:30:00+00:00"}}))
    assert session_for_new_run(folder, "X", TaskId.HD, date(2026, 12, 14)).session == 1
    assert session_for_new_run(folder, "X", TaskId.HD, date(2026, 12, 15)).session == 2


def test_resume_after_the_last_row_just_closes_the_session(subject: str) -> None:
    settings = load_settings()
    p = prepare(
        Request(
            subject=subject,
            task="PD",
            amplitude_ma=2.0,
            seed=1,
            repetitions=1,
            phases=(PhaseId.VALIDATION,),
        ),
        settings,
    )
    r, rec = p.runner, p.recorder
    rec.apply(r.begin())
    for k in range(3):
        if k:
            rec.apply(r.next())
        rec.apply(r.deliver())
        r.delivered(k * 3.0, k * 3.0 + 1.0)
        rec.apply(r.respond(r.stimulus, k * 3.0 + 1.5))
    # killed here, before the ending was written
    p.close()
    again = prepare(Request(subject=subject, task="PD", resume=True), settings)
    again.close()
    prov = json.loads(again.paths.sidecar.read_text())["psychotact"]
    assert again.runner.stage == Stage.FINISHED, again.runner.stage
    assert prov["Status"] == "complete" and prov["EndTime"] and len(prov["Interruptions"]) == 1
    assert again.runner.stage == Stage.FINISHED and len(again.runner.rows) == 3


def test_a_closed_sessions_files_take_no_more_writes(subject: str) -> None:
    """Once the session's files are closed (its lock given back on the releases' thread),
    a late writer (the app's connect worker: its run record, the traffic log) is refused
    with the error the callers handle, and nothing is written in the session's folder."""
    from psychotact.files.durable import LogFailed

    p = prepare(Request(subject=subject, task="SiD", amplitude_ma=2.0, seed=9), load_settings())
    traffic = p.paths.traffic_log
    with p.recorder.open_own(traffic) as stream:  # open: written like any other
        stream.write("a line\n")
    sidecar = p.paths.sidecar.read_bytes()
    p.close()
    traffic.unlink()
    with pytest.raises(LogFailed, match="the session's files are closed: Status not recorded"):
        p.recorder.update_provenance(Status="running")
    with pytest.raises(OSError, match="the session's files are closed"):
        p.recorder.open_own(traffic)
    assert p.paths.sidecar.read_bytes() == sidecar and not traffic.exists()
