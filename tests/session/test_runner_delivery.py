"""Delivery judged from what the box acknowledged; every delivered stimulus keeps a row."""

from __future__ import annotations

from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId
from psychotact.session.judge import delivery_fault
from psychotact.session.log import TrialLog, read_rows
from psychotact.session.runner import AppendRow, SessionFinished, SessionRunner, Stage
from psychotact.session.schedule import make_schedule

PD = protocol_for("PD")
PLANNED = frozenset({1, 2, 5})


def runner(rows=()) -> SessionRunner:
    schedule = make_schedule(PD, phases=[PhaseId.SUPERVISED], seed=3, repetitions=2)
    return SessionRunner(PD, schedule, rows, source="pads", skip_introduction=not rows)


def rows_of(effects: list) -> list:
    return [e.row for e in effects if isinstance(e, AppendRow)]


def test_the_judgement() -> None:
    assert delivery_fault(PLANNED, PLANNED) is None
    assert delivery_fault(frozenset(), frozenset()) is None  # nothing drivable was planned
    assert delivery_fault(PLANNED, frozenset()) == "nothing acknowledged by the stimulator"
    assert delivery_fault(PLANNED, frozenset({1, 2})) == "pads 5 not acknowledged"
    assert "pads 9 acknowledged but not planned" in (delivery_fault(PLANNED, PLANNED | {9}) or "")


def test_a_trial_delivered_as_planned_waits_for_its_answer() -> None:
    r = runner()
    r.deliver()
    assert r.delivered(0.0, 1.0, planned=PLANNED, acknowledged=PLANNED) == []
    assert r.stage == Stage.RESPONDING and r.undelivered_in_a_row == 0


def test_missing_wrong_or_no_pads_make_the_trial_invalid_and_requeued() -> None:
    r = runner()
    total = r.trial_total
    for k, acked in enumerate([frozenset({1, 2}), frozenset({7, 8}), frozenset()]):
        first = r.stimulus
        r.deliver()
        effects = r.delivered(k * 3.0, k * 3.0 + 1.0, planned=PLANNED, acknowledged=acked)
        (row,) = rows_of(effects)
        assert not row.valid and row.response is None and row.stimulus == first
        assert row.invalid_reason and "not delivered as planned" in row.invalid_reason
        assert r.stage == Stage.READY and r.current is not None and r.current.trial == k + 2
        assert r.trial_total == total + k + 1  # presented again at the end of the phase
        assert r.queues[PhaseId.SUPERVISED][-1].requeued_from == k + 1
        assert r.undelivered_in_a_row == k + 1
    assert "pads 7,8 acknowledged but not planned" in r.rows[1].invalid_reason
    assert "nothing acknowledged" in r.rows[2].invalid_reason


def test_abort_before_the_answer_keeps_the_delivered_stimulus_as_a_row() -> None:
    r = runner()
    r.deliver()
    r.delivered(0.0, 1.0, {"pads_delivered": "1,2,5"}, planned=PLANNED, acknowledged=PLANNED)
    effects = r.abort()
    (row,) = rows_of(effects)
    assert not row.valid and row.interrupted and row.response is None
    assert row.onset == 0.0 and row.pads_delivered == "1,2,5"
    assert row.invalid_reason == "session aborted before an answer"
    assert isinstance(effects[-1], SessionFinished) and r.stage == Stage.ABORTED
    # resumed: the aborted trial is done with, and presented again at the end of the phase
    again = runner(r.rows)
    assert again.current is not None and again.current.trial == 2
    assert again.queues[PhaseId.SUPERVISED][-1].requeued_from == 1


def test_abort_during_the_stimulus_and_after_a_pause_keep_it_too() -> None:
    r = runner()
    r.deliver()
    (row,) = rows_of(r.abort())
    assert not row.valid and row.interrupted
    assert row.invalid_reason == "session aborted during the stimulus"

    r = runner()
    r.deliver()
    r.delivered(0.0, 1.0, planned=PLANNED, acknowledged=PLANNED)
    r.pause()
    (row,) = rows_of(r.abort())
    assert row.interrupted and not row.valid


def test_nothing_delivered_nothing_logged() -> None:
    r = runner()
    assert rows_of(r.abort()) == []  # READY: no stimulus went out


def test_a_stopped_stimulus_that_was_acknowledged_is_a_row() -> None:
    r = runner()
    r.deliver()
    effects = r.delivery_stopped("link lost", 0.0, 0.4, acknowledged=frozenset({1}))
    (row,) = rows_of(effects)
    assert not row.valid and row.interrupted and row.invalid_reason == "stimulus stopped: link lost"
    assert r.stage == Stage.READY and r.current is not None and r.current.trial == 2
    # nothing acknowledged: nothing felt; the same trial is presented again
    r.deliver()
    assert rows_of(r.delivery_stopped("F12")) == [] and r.current.trial == 2


def test_the_log_keeps_the_reason_and_reads_it_back(tmp_path) -> None:
    r = runner()
    r.deliver()
    (row,) = rows_of(r.delivered(0.0, 1.0, planned=PLANNED, acknowledged=frozenset({1})))
    with TrialLog(tmp_path / "log.tsv") as log:
        log.append(row)
    (back,), _ = read_rows(tmp_path / "log.tsv")
    assert (
        back == row and back.invalid_reason == "not delivered as planned: pads 2,5 not acknowledged"
    )
