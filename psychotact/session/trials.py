"""A session's trials with a simulated subject: the one loop of the headless session and
of the in-process rehearsal (:mod:`psychotact.session.rehearsal`).

Each trial: the runner's Deliver, the source presents through the player (its window
opened first, so an interrupt settles this presentation), :func:`settle` judges it from
the box's acknowledgements, and the subject takes its turn
(:meth:`~psychotact.session.observer.SimulatedObserver.turn`) on what was delivered.
Every effect the runner returns goes to ``apply`` (the recorder's, in a session; a
rehearsal keeps only the runner's rows). What differs between the two callers is only
the player, the source and the clock: a session's driver and box, a rehearsal's perfect
link on a counting clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol as TypingProtocol

from psychotact.errors import DeviceError, InputError
from psychotact.files.durable import LogFailed
from psychotact.model.mapping import Mapping as PadMapping
from psychotact.model.protocol import Protocol
from psychotact.session.observer import SimulatedObserver
from psychotact.session.plan import Delivery, StimulusPlan, expected_pads
from psychotact.session.runner import Effect, PhaseSummary, SessionRunner, Stage
from psychotact.session.settle import MAX_UNDELIVERED_IN_A_ROW, settle
from psychotact.session.sources import Player, StimulusSource
from psychotact.session.view import describe, trial_line

INTER_TRIAL_S = 1.0


class TrialPlayer(Player, TypingProtocol):
    """A player whose presentation is opened before the runner's Deliver."""

    def begin(self, expected: frozenset[int] = frozenset()) -> object: ...

    def so_far(self, stopped: str) -> Delivery: ...


class TrialClock(TypingProtocol):
    def now(self) -> float: ...

    def idle(self, seconds: float) -> None: ...


@dataclass
class Trials:
    """What the loop runs: the runner, where its effects go, the protocol and mapping."""

    runner: SessionRunner
    apply: Callable[[Sequence[Effect]], None]
    protocol: Protocol
    mapping: PadMapping


def run_trials(
    trials: Trials,
    player: TrialPlayer,
    source: StimulusSource,
    observer: SimulatedObserver,
    clock: TrialClock,
    summaries: list[PhaseSummary],
    say: Callable[[str], None] = lambda _text: None,
    progress: Callable[[str], None] = lambda _text: None,
    presented: Callable[[Delivery], None] | None = None,
    on_plan: Callable[[StimulusPlan], None] | None = None,
    link_error: Callable[[], str | None] = lambda: None,
) -> None:
    """Every trial the runner has left, the subject ``observer`` answering; each phase's
    summary appended to ``summaries`` (and said). ``presented``: told each delivery
    (the recording); ``link_error``: the player's log error when a stop cut a trial."""
    runner, apply, protocol = trials.runner, trials.apply, trials.protocol
    apply(runner.begin())
    while not runner.done:
        if runner.phase is not None and runner.current is not None:
            line = trial_line(runner.queues[runner.phase], runner.current.trial)
            progress(f"{runner.phase.value}: {line}")
        if runner.stage == Stage.PHASE_DONE:
            summary = runner.last_summary
            if summary:
                summaries.append(summary)
                say(describe(summary))
            apply(runner.begin())
            continue
        if runner.stage != Stage.READY:
            raise InputError(f"headless run stuck in stage {runner.stage}")
        clock.idle(INTER_TRIAL_S)
        stim_class = protocol.stim_class(runner.stimulus or "")
        expected = expected_pads(stim_class, trials.mapping)
        player.begin(expected)  # before Deliver: an interrupt from here on settles it
        apply(runner.deliver())
        delivery = source.present(player, stim_class, expected, on_plan=on_plan)
        if presented is not None:
            presented(delivery)
        trial = runner.current.trial if runner.current else 0
        phase = runner.phase
        apply(settle(runner, delivery, source.name))
        if delivery.stopped:
            apply(runner.abort())
            log_error = link_error()
            if log_error:  # a log that cannot be written, like the session's own files
                raise LogFailed(f"{log_error}; stimulation stopped, everything else is kept")
            raise DeviceError(f"stimulation stopped during {phase} trial: {delivery.stopped}")
        if runner.stage != Stage.RESPONDING:  # not delivered as planned: logged invalid
            row = runner.last_row
            reason = row.invalid_reason if row else "invalid"
            say(f"{phase} trial {trial}: {reason}; presented again at the end of the phase")
            if runner.undelivered_in_a_row >= MAX_UNDELIVERED_IN_A_ROW:
                apply(runner.abort())
                hint = (
                    "check the stimulator link (or lower --speed)"
                    if runner.last_fault_link
                    else "nothing to present"
                )
                raise DeviceError(
                    f"{runner.undelivered_in_a_row} trials in a row were not delivered as "
                    f"planned ({hint}; the last: {reason}); resume with --resume"
                )
            continue
        # the subject's turn: shown in familiarization; else it answers, and learns if
        # the phase tells it
        answer = observer.turn(protocol.phase(runner.phase), stim_class.id, delivery.changes)
        if answer is not None:
            clock.idle(answer.response_time_s)
            chosen = protocol.stim_class(answer.class_id)
            apply(runner.respond(chosen.id, clock.now(), key=chosen.key))
        apply(runner.next())
    final = runner.last_summary
    if final and (not summaries or summaries[-1] is not final):
        summaries.append(final)
        say(describe(final))
