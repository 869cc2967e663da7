"""What the session screen says, as plain text from the runner's state (pure).

Kept apart from the widgets so that "validation never shows correctness" is a
property of these functions, testable without a screen.
"""

from __future__ import annotations

from dataclasses import dataclass

from psychotact.model.protocol import PhaseId
from psychotact.model.words import plural
from psychotact.session.runner import PhaseSummary, QueueItem, SessionRunner, Stage

PROMPTS = {
    Stage.INTRODUCTION: "Introduction: explain the principle and the mapping.  Enter: start",
    Stage.READY: "Space: present the stimulus",
    Stage.DELIVERING: "Stimulating ...",
    Stage.PAUSED: "Paused.  p: continue",
    Stage.FINISHED: "Session complete.  Escape: back",
    Stage.ABORTED: "Session aborted; Resume on the set-up screen continues it.  Escape: back",
}


def describe(summary: PhaseSummary) -> str:
    """A phase's summary line, with its accuracy once the phase is over.

    For validation only the accuracy, never a word about correctness: the
    screen may be in the subject's sight.
    """
    line = (
        f"{summary.phase.value}: {plural(summary.presented, 'presentation')}, {summary.valid} valid"
    )
    if summary.accuracy is None:
        return line
    if summary.phase == PhaseId.VALIDATION:
        return f"{line}, {_accuracy(summary)}"
    return f"{line}, {summary.correct}/{summary.answered} correct, accuracy {100 * summary.accuracy:.1f} %"


def _accuracy(summary: PhaseSummary) -> str:
    assert summary.accuracy is not None
    return (
        f"accuracy {100 * summary.accuracy:.1f} % ({summary.correct} of {summary.answered} answers)"
    )


def session_summary(r: SessionRunner) -> str:
    """At the end: every phase's line with its accuracy (worded alike for every phase)."""
    lines = []
    for p in r.schedule.phases:
        s = r.summary(p.phase)
        line = f"{s.phase.value}: {plural(s.presented, 'presentation')}, {s.valid} valid"
        lines.append(f"{line}, {_accuracy(s)}" if s.accuracy is not None else line)
    head = "Session complete" if r.stage == Stage.FINISHED else "Session aborted"
    return "\n".join([head + ":", *lines])


@dataclass(frozen=True)
class TrialView:
    trial: str  # "Trial 3 of 30", or "30 trials" before the first
    progress: tuple[int, int]  # done, total
    apply: str  # "Apply: Index"
    instruction: str
    prompt: str
    feedback: str  # supervised only
    summary: str  # at a phase's end
    familiarization: bool  # show the live view (the hand, the pads) during familiarization


def keys_line(r: SessionRunner) -> str:
    """The answer keys, while the phase asks for answers (familiarization asks none)."""
    if not r.takes_answers:
        return ""
    return "Answers: " + "   ".join(f"[b]{c.key}[/b] {c.label}" for c in r.protocol.classes)


def _ends(r: SessionRunner) -> str | None:
    """What moving on from the trial under way ends, on its phase's last trial: "this
    phase" or "the session"; None before."""
    queue = r.queues[r.phase] if r.phase else []
    if r.current is None or r.current.trial < len(queue):
        return None
    return "the session" if r.phase_index + 1 >= len(r.schedule.phases) else "this phase"


def prompt(r: SessionRunner) -> str:
    # Familiarization said "Space: next stimulus   Enter: next" (two keys, no difference
    # said), and on a phase's last trial Space ended the phase while promising a stimulus.
    ends = _ends(r)
    if r.stage == Stage.RESPONDING:
        if r.phase == PhaseId.FAMILIARIZATION:
            if ends:
                return f"Space or Enter: end {ends} (its last trial)   r: repeat   x: invalid"
            return "Space: next stimulus now   Enter: next trial, not presented   r: repeat   x: invalid"
        return "Answer: press the key of what the subject felt (Answers, below)   r: repeat   x: invalid"
    if r.stage == Stage.ANSWERED:
        row = r.last_row
        given = r.protocol.stim_class(row.response).label if row and row.response else "-"
        undo = "" if r.undo_refused() else "   Backspace: undo"
        space = f"Space: end {ends}" if ends else "Space: next stimulus"  # fits 100 columns
        return f"Answered: {given}.  {space}{undo}   x: invalid"
    if r.stage == Stage.PHASE_DONE:
        return f"{r.phase.value if r.phase else ''} done.  Enter: next phase"
    return PROMPTS.get(r.stage, "")


def _planned(queue: list[QueueItem]) -> int:
    """The plan's trials in a phase's queue (not those presented again)."""
    return sum(1 for q in queue if q.scheduled is not None)


def planned_trial(queue: list[QueueItem], item: QueueItem) -> int:
    """The plan's trial (1-based) that ``item`` presents: its own place in the plan, or,
    presented again, the place of the trial it repeats (through every repeat of it)."""
    while item.scheduled is None and item.requeued_from is not None:
        item = queue[item.requeued_from - 1]
    return item.scheduled or 0


def trial_line(queue: list[QueueItem], trial: int) -> str:
    """The trial under way in the plan's numbers: "Trial 2 of 30". A trial left invalid
    (x, an abort, a stop) is presented again after the plan's last; that presentation is
    the plan's trial it repeats, "Trial 1 of 30 again (logged as trial 31)", and the ones
    still to come say so: "Trial 2 of 30, then trial 1 again". After a resume the line
    read "Trial 2 of 31", counting the aborted trial's second presentation as a trial of
    the plan (issue 31's walk)."""
    planned = _planned(queue)
    item = queue[trial - 1]
    if item.scheduled is not None:
        text = f"Trial {item.scheduled} of {planned}"
    else:
        text = f"Trial {planned_trial(queue, item)} of {planned} again (logged as trial {trial})"
    again = [planned_trial(queue, q) for q in queue[max(trial, planned) :]]
    if len(again) > 3:
        text += f", then {len(again)} trials again"
    elif again:
        word = "trial" if len(again) == 1 else "trials"
        text += f", then {word} {', '.join(map(str, again))} again"
    return text


def trial_view(r: SessionRunner) -> TrialView:
    phase = r.phase
    cls = r.protocol.stim_class(r.stimulus) if r.stimulus else None
    if r.current and phase:
        trial = trial_line(r.queues[phase], r.current.trial)
    elif r.stage == Stage.ABORTED and phase:
        # the queue's length would count the aborted trial's re-presentation, which only
        # a resume gives ("31 trials" for a phase of 30)
        ran = len(r.phase_rows)
        trial = f"aborted after {plural(ran, 'trial')}: a resume presents the {r.trial_total - ran} left"
    elif r.stage == Stage.FINISHED:  # the line was empty
        trial = f"every phase done: {plural(len(r.rows), 'presentation')}"
    else:  # the plan's count: at a phase's end the queue also counts trials presented again
        trial = f"{_planned(r.queues[phase])} trials" if phase else ""
    summary = r.last_summary if r.stage in (Stage.PHASE_DONE, Stage.FINISHED) else None
    return TrialView(
        trial=trial,
        progress=(len(r.phase_rows), max(r.trial_total, 1)),
        apply=f"Apply: {cls.label}" if cls else "",
        instruction=cls.instruction if cls else "",
        prompt=prompt(r),
        feedback=r.feedback() or "",
        summary=describe(summary) if summary else "",
        # not at the phase's end: its summary takes the room (at 100x30 the screen scrolled)
        familiarization=phase == PhaseId.FAMILIARIZATION
        and not r.done
        and r.stage != Stage.PHASE_DONE,
    )
