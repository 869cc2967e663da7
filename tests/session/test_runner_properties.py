"""Any sequence of experimenter actions: the log file always equals the runner's rows, and a
completed phase holds every scheduled presentation exactly once, in schedule order."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId
from psychotact.session.log import TrialLog, read_rows
from psychotact.session.runner import AppendRow, RemoveLastRow, SessionRunner, Stage
from psychotact.session.schedule import make_schedule

PD = protocol_for("PD")
ACTIONS = [
    "begin",
    "deliver",
    "delivered",
    "stopped",
    "right",
    "wrong",
    "undo",
    "invalid",
    "next",
    "repeat",
    "pause",
    "unpause",
]
# Whole trials too, so that random sequences get through the phases.
MACROS = {
    "trial_right": ["begin", "deliver", "delivered", "right", "next"],
    "trial_wrong": ["begin", "deliver", "delivered", "wrong", "next"],
    "trial_seen": ["begin", "deliver", "delivered", "next"],
}


def _do(r: SessionRunner, action: str, t: float) -> list:
    wrong = next((c for c in PD.class_ids if c != r.stimulus), PD.class_ids[0])
    return {
        "begin": r.begin,
        "deliver": r.deliver,
        "next": r.next,
        "undo": r.undo,
        "invalid": r.mark_invalid,
        "repeat": r.repeat,
        "pause": r.pause,
        "unpause": r.unpause,
        "delivered": lambda: r.delivered(t, t + 0.5),
        "stopped": lambda: r.delivery_stopped("F12"),
        "right": lambda: r.respond(r.stimulus, t + 1) if r.stimulus else [],
        "wrong": lambda: r.respond(wrong, t + 1) if r.stimulus else [],
    }[action]()


def _expand(steps: list[str]) -> list[str]:
    return [a for step in steps for a in MACROS.get(step, [step])]


@given(
    steps=st.lists(st.sampled_from(ACTIONS + 3 * list(MACROS)), max_size=120),
    seed=st.integers(0, 99),
)
@settings(max_examples=60, deadline=None)
def test_log_mirrors_the_runner_and_phases_are_complete(steps: list[str], seed: int) -> None:
    actions = _expand(steps)
    schedule = make_schedule(
        PD, phases=[PhaseId.FAMILIARIZATION, PhaseId.VALIDATION], seed=seed, repetitions=2
    )
    r = SessionRunner(PD, schedule)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.tsv"
        log = TrialLog(path)
        for k, action in enumerate(actions):
            for effect in _do(r, action, float(k)):
                if isinstance(effect, AppendRow):
                    log.append(effect.row)
                elif isinstance(effect, RemoveLastRow):
                    assert log.remove_last() == effect.row
        log.close()
        rows, _ = read_rows(path)
    assert rows == r.rows
    for phase in schedule.phases:
        got = [x for x in rows if x.phase == phase.phase]
        assert [x.trial for x in got] == list(range(1, len(got) + 1))
        scheduled = [x.stimulus for x in got if x.scheduled_trial is not None]
        assert scheduled == list(phase.stimuli[: len(scheduled)])
        invalid = [x for x in got if not x.valid]
        finished = r.stage == Stage.FINISHED or r.phase_index > schedule.phase_ids.index(
            phase.phase
        )
        if finished:  # a closed phase: everything scheduled, and every invalid one presented again
            assert len(scheduled) == phase.n_trials
            assert len(got) == phase.n_trials + len(invalid)
            requeued = sorted(x.requeued_from for x in got if x.requeued_from is not None)
            assert requeued == sorted(x.trial for x in invalid)
    # and the runner rebuilt from the file continues at the same place
    again = SessionRunner(PD, schedule, rows, skip_introduction=True)
    if r.current is not None and r.stage in (Stage.READY, Stage.DELIVERING, Stage.RESPONDING):
        assert (again.phase, again.current.trial) == (r.phase, r.current.trial)
