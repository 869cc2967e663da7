"""The screen's texts: validation never says anything about correctness, whatever happens."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.files.protocols import protocol_for
from psychotact.model.protocol import PhaseId
from psychotact.session.runner import SessionRunner, Stage
from psychotact.session.schedule import make_schedule
from psychotact.session.view import trial_view

SID = protocol_for("SiD")
WORDS = ("correct", "incorrect", "it was", "wrong", "right")

# Whole steps an experimenter takes, so random sequences reach every phase.
steps = st.lists(
    st.sampled_from(
        [
            "right",
            "wrong",
            "invalid",
            "undo_then_wrong",
            "repeat_then_right",
            "pause",
            "stop_mid_stimulus",
            "next",
        ]
    ),
    min_size=1,
    max_size=40,
)


def _texts(r: SessionRunner) -> str:
    v = trial_view(r)
    return " ".join((v.prompt, v.feedback, v.summary, v.apply, v.instruction, v.trial)).lower()


def _step(r: SessionRunner, step: str, t: float) -> None:
    if r.stage in (Stage.INTRODUCTION, Stage.PHASE_DONE):
        r.begin()
    if r.stage == Stage.ANSWERED:
        r.next()
    if r.stage != Stage.READY:
        return
    r.deliver()
    if step == "stop_mid_stimulus":
        r.delivery_stopped("F12")
        return
    r.delivered(t, t + 0.5)
    if step == "pause":
        r.pause()
        r.unpause()
    if step == "repeat_then_right":
        r.repeat()
        r.delivered(t + 1, t + 1.5)
    wrong = next(c for c in SID.class_ids if c != r.stimulus)
    if step == "invalid":
        r.mark_invalid()
    elif step == "undo_then_wrong":
        r.respond(r.stimulus or "", t + 2)
        r.undo()
        r.respond(wrong, t + 2)
    elif step in ("right", "repeat_then_right", "pause"):
        r.respond(r.stimulus or "", t + 2)
    elif step == "wrong":
        r.respond(wrong, t + 2)


@given(actions=steps, seed=st.integers(0, 1000))
@settings(max_examples=80, deadline=None)
def test_nothing_about_correctness_in_validation(actions: list[str], seed: int) -> None:
    schedule = make_schedule(
        SID, phases=[PhaseId.SUPERVISED, PhaseId.VALIDATION], seed=seed, repetitions=1
    )
    r = SessionRunner(SID, schedule)
    for k, step in enumerate(actions):
        _step(r, step, 10.0 * k)
        in_validation = r.phase == PhaseId.VALIDATION or (
            r.stage == Stage.FINISHED
            and r.last_summary
            and r.last_summary.phase == PhaseId.VALIDATION
        )
        if in_validation:
            text = _texts(r)
            assert not any(w in text for w in WORDS), (step, text)
        elif r.stage == Stage.ANSWERED and r.last_row and r.last_row.response:
            assert trial_view(r).feedback  # supervised: the experimenter gets a line to say


def test_the_steps_reach_validation_and_its_end() -> None:
    r = SessionRunner(
        SID,
        make_schedule(SID, phases=[PhaseId.SUPERVISED, PhaseId.VALIDATION], seed=1, repetitions=1),
    )
    for k in range(9):
        _step(r, "wrong", 10.0 * k)
        if k == 5:
            assert r.phase == PhaseId.VALIDATION and r.stage == Stage.ANSWERED
            assert "correct" not in _texts(r)
    r.next()
    assert r.stage == Stage.FINISHED and "validation: 4 presentations" in trial_view(r).summary
    assert "correct" not in _texts(r)


def test_after_a_stimulus_the_prompt_says_how_to_answer() -> None:
    """It read "Answer key", which a new experimenter took for a key labelled so."""
    schedule = make_schedule(SID, phases=[PhaseId.SUPERVISED], seed=1, repetitions=1)
    r = SessionRunner(SID, schedule)
    r.begin()
    r.deliver()
    r.delivered(0.0, 0.5)
    assert r.stage == Stage.RESPONDING
    assert "press the key of what the subject felt" in trial_view(r).prompt


def test_after_an_abort_the_trial_line_counts_what_ran_and_what_a_resume_presents() -> None:
    """Issue 31: after an abort it read "31 trials" for a phase of 30: the queue's length,
    with the aborted trial queued again for a presentation this session never gives."""
    schedule = make_schedule(SID, phases=[PhaseId.SUPERVISED], seed=1, repetitions=1)
    r = SessionRunner(SID, schedule)
    planned = r.trial_total
    r.begin()
    r.deliver()
    r.delivered(0.0, 0.5)
    r.respond(r.stimulus or "", 1.0)
    r.next()
    r.deliver()
    r.delivered(2.0, 2.5)
    r.abort()  # before an answer: its row is kept (valid=0), presented again on resume
    assert r.stage == Stage.ABORTED
    trial = trial_view(r).trial
    assert trial == f"aborted after 2 trials: a resume presents the {planned - 1} left", trial


def test_a_count_of_one_is_said_in_the_singular() -> None:
    """Issue 31 (found walking the tour): an abort after the first familiarization trial read
    "familiarization: 1 presentations, 0 valid" (and "aborted: 1 rows in ...")."""
    from psychotact.model.words import plural
    from psychotact.session.view import describe, session_summary

    schedule = make_schedule(SID, phases=[PhaseId.FAMILIARIZATION], seed=1, repetitions=1)
    r = SessionRunner(SID, schedule)
    r.begin()
    r.deliver()
    r.delivered(0.0, 0.5)
    r.abort()
    assert describe(r.summary(PhaseId.FAMILIARIZATION)).startswith(
        "familiarization: 1 presentation,"
    )
    assert "familiarization: 1 presentation, 0 valid" in session_summary(r)
    assert (plural(1, "row"), plural(0, "row"), plural(2, "row")) == ("1 row", "0 rows", "2 rows")


def test_a_finished_session_s_trial_line_says_it_is_done() -> None:
    """Issue 31 (found walking the tour): a finished session's progress box had an empty line."""
    schedule = make_schedule(SID, phases=[PhaseId.VALIDATION], seed=1, repetitions=1)
    r = SessionRunner(SID, schedule)
    r.begin()
    t = 0.0
    while r.stage != Stage.FINISHED:
        r.deliver()
        r.delivered(t, t + 0.5)
        r.respond(r.stimulus or "", t + 1.0)
        r.next()
        t += 2.0
    assert trial_view(r).trial == f"every phase done: {len(r.rows)} presentations"


def test_at_a_phase_s_end_the_trial_line_counts_the_plan_s_trials() -> None:
    """Issue 31's tmux walk: a familiarization of 6 with one trial presented again read
    "7 trials" at its end, above "familiarization: 7 presentations, 6 valid"."""
    schedule = make_schedule(
        SID, phases=[PhaseId.FAMILIARIZATION, PhaseId.VALIDATION], seed=1, repetitions=1
    )
    r = SessionRunner(SID, schedule)
    planned = schedule.phase(PhaseId.FAMILIARIZATION).n_trials
    r.begin()
    r.deliver()
    r.delivered(0.0, 0.5)
    r.mark_invalid()  # presented again after the plan's last
    while r.stage != Stage.PHASE_DONE:
        r.deliver()
        r.delivered(0.0, 0.5)
        r.next()
    assert len(r.phase_rows) == planned + 1
    assert trial_view(r).trial == f"{planned} trials"
