"""A presentation settled once, from one record: the box's acknowledgements (pure).

A presentation is a window on the session clock, what was planned for it, and the
driver's acknowledgement log (:class:`~psychotact.stim.acks.Acknowledged` entries).
:func:`acknowledged` builds its :class:`~psychotact.session.plan.Delivery` from the log
alone: the states the box confirmed (what the simulated subject feels, what
``events.tsv`` says), onset and offset, pads, on-time. :func:`settle` hands it to the
runner: the one place a trial's outcome is decided, for the headless loop and the
session screen alike. Neither depends on how the pads were decided (a plan, the live
loop, an online coder): only on the window, the plan and the log.

:func:`delivery_fault` judges whether it was delivered as planned. A presentation is
valid only when the box acknowledged exactly what was planned: the planned pads (those
with a working amplitude) and no other, ended (all off), for as long as the plan
stimulates (less the link's onset latency, within ``ON_TIME_TOLERANCE_S`` of real time:
a frozen or held-up process lengthens or cuts it), with no suspend of the computer in
between, its state known throughout, and (a live trial) the e-skin read in time. A plan that drives nothing is never valid: the
subject felt nothing the log could name.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from psychotact.model.mapping_text import ranges as pad_ranges
from psychotact.session.plan import ON_TIME_TOLERANCE_S, Delivery, PadChange, on_span, pad_list
from psychotact.session.runner import Effect, SessionRunner, Stage
from psychotact.stim.acks import Acknowledged

# After this many trials in a row not delivered as planned, the session stops: the link
# is not fit (a box dropping commands, a link too slow for --speed), or there is nothing
# to present (no working amplitude, no contact detected). It never loops.
MAX_UNDELIVERED_IN_A_ROW = 3


NOTHING_TO_PRESENT = (
    "nothing to present: no planned pad has a working amplitude (or no contact reached one)"
)


@dataclass(frozen=True)
class Fault:
    reason: str
    link: bool = True  # the stimulator or its link (False: there was nothing to present)


def delivery_fault(d: Delivery) -> Fault | None:
    """Why the delivery differs from the plan, or None when the box ran it as planned."""
    if d.lag_s > ON_TIME_TOLERANCE_S:  # the live loop read the touch late: what drove the
        # pads is not the hand's timing (before any other reason: it explains them)
        return Fault(
            f"the e-skin was read {d.lag_s:.2f} s behind the hand (tolerance "
            f"{ON_TIME_TOLERANCE_S:g} s): the pads followed the touch late; the session was held up"
        )
    if not d.planned:  # whatever decided the pads (a plan, the live contacts) chose none
        return Fault(NOTHING_TO_PRESENT, link=False)
    if not d.known:
        return Fault("what the stimulator ran is not known (a command failed or a reply was lost)")
    acknowledged = d.pads
    if not acknowledged:
        return Fault("nothing acknowledged by the stimulator")
    parts = []
    missing, extra = d.planned - acknowledged, acknowledged - d.planned
    if missing:
        parts.append(f"pads {pad_ranges(missing)} not acknowledged")
    if extra:
        parts.append(f"pads {pad_ranges(extra)} acknowledged but not planned")
    if parts:
        return Fault("; ".join(parts))
    if not d.ended:
        return Fault("the stimulator did not acknowledge the end of the stimulus")
    if d.suspended_s > d.tolerance_s:
        return Fault(
            f"the computer was suspended for {d.suspended_s:.1f} s during the stimulus: "
            "how long the box stimulated is not known"
        )
    if d.planned_on_s is not None:
        # the box's first state comes a link's latency after it was asked: so much less
        expected = d.planned_on_s - d.onset_lag_s
        if abs(d.on_s - expected) > d.tolerance_s:
            return Fault(
                f"the box stimulated for {d.on_s:.2f} s, planned {expected:.2f} s "
                f"(tolerance {d.tolerance_s:.2g} s): the session was held up"
            )
    return None


class Asked(NamedTuple):
    """One state asked of the driver through a window: its number, when (session clock),
    the pads it drives."""

    seq: int
    t: float
    pads: frozenset[int]


@dataclass(frozen=True)
class Played:
    """What the player knows of one presentation, apart from what the box said."""

    start: float  # session clock: before the presentation's first command
    end: float  # once its replies were in (or it stopped)
    expected: frozenset[int]  # the class's pads (for pads_missing)
    planned: frozenset[int]  # the pads it meant to drive
    planned_on_s: float | None = None  # how long the plan stimulates (None: not planned)
    stopped: str | None = None
    sent: bool = False  # a stimulating state was written to the stimulator
    asked_onset: float | None = None  # session clock: its first stimulating state asked
    suspended_s: float = 0.0  # suspended time (a clock that counts it) in the window
    tolerance_s: float = ON_TIME_TOLERANCE_S  # in session seconds
    # The states asked through the window, when what was asked is the plan (the live
    # loop, an online coder): ``planned`` and ``planned_on_s`` are then those of the
    # states the driver did not supersede (see :func:`carried`), not the fields above.
    asked: tuple[Asked, ...] | None = None


def carried(asked: Sequence[Asked], entries: Sequence[Acknowledged]) -> tuple[Asked, ...]:
    """The asked states that were the box's to run: every state but those the driver
    superseded. A state a newer one replaced before it went out (the coding moved on
    while the link was busy: coalesced) never reached the box; the log says so, as a
    state it settled (an entry's ``seq`` at or past it) that it never ran on its own (no
    entry with its number). A state the log has not settled (sent, never confirmed)
    stays planned: its pads not acknowledged make the trial invalid."""
    settled = max((e.seq for e in entries), default=0)
    ran = {e.seq for e in entries}
    return tuple(a for a in asked if a.seq in ran or a.seq > settled)


def _change(t: float, entry: Acknowledged) -> PadChange:
    pads = entry.pads
    levels = tuple((p, pads[p].amp_ma, pads[p].width_us) for p in sorted(pads))
    return PadChange(t, frozenset(pads), levels)


def acknowledged(
    played: Played,
    entries: Sequence[Acknowledged],
    to_session: Callable[[float], float] = lambda t: t,
) -> Delivery:
    """The presentation as the box acknowledged it, from ``entries`` (the driver's record
    from the window's start on: the entry in force then, and every later one;
    ``to_session`` maps the driver's clock to the session's)."""
    timeline: list[tuple[float, Acknowledged]] = []
    # The last state asked through the window (the live loop's): an entry that settles the
    # window's own states is the window's, even mapped past its end. The window ends once
    # the box's replies are in, right after the driver's last entry (0.1 ms at load 8), and
    # ``to_session`` maps the driver's clock with an offset measured once, to within a
    # descheduling: cut off, that entry left a state it settled (superseded, never sent)
    # planned, its pads "not acknowledged".
    own = max((a.seq for a in played.asked), default=0) if played.asked is not None else None
    for e in entries:
        t = max(played.start, to_session(e.t))
        if t > played.end:
            if own is None or e.seq > own:
                break
            t = played.end
        timeline.append((t, e))
    planned, planned_on_s = played.planned, played.planned_on_s
    asked_onset = played.asked_onset
    if played.asked is not None:  # the plan is what was asked, less what never went out
        ran = carried(played.asked, [e for _, e in timeline])
        planned = frozenset().union(*(a.pads for a in ran))
        planned_on_s = on_span([PadChange(a.t, a.pads) for a in ran])
        asked_onset = next((a.t for a in ran if a.pads), asked_onset)
    known = all(e.known for _, e in timeline)
    on = [i for i, (_, e) in enumerate(timeline) if e.pads]
    changes: tuple[PadChange, ...] = ()
    if not on:
        onset, offset, ended = played.start, played.end, True
    else:
        first, last = on[0], on[-1]
        ended = last + 1 < len(timeline)
        onset = timeline[first][0]
        offset = timeline[last + 1][0] if ended else played.end
        kept: list[PadChange] = []
        for t, e in timeline[first : last + 2]:
            c = _change(t - onset, e)
            if not kept or kept[-1].state != c.state:
                kept.append(c)
        changes = tuple(kept)
    return Delivery(
        onset,
        max(onset, offset),
        changes,
        played.expected,
        played.start,
        played.end,
        played.stopped,
        planned=planned,
        known=known,
        sent=played.sent or bool(on),
        ended=ended,
        on_s=on_span(changes) if ended else max(0.0, played.end - onset) if on else 0.0,
        planned_on_s=planned_on_s,
        onset_lag_s=onset - asked_onset if on and asked_onset is not None else 0.0,
        suspended_s=played.suspended_s,
        tolerance_s=played.tolerance_s,
    )


def settle(runner: SessionRunner, delivery: Delivery, source: str) -> list[Effect]:
    """The presentation under way is over: its row (invalid, and re-queued, unless the box
    ran it as planned) or its answer to wait for. A stopped presentation that sent a
    stimulating state, or whose state is not known, keeps its row (``interrupted=1``)."""
    if runner.stage != Stage.DELIVERING:
        return []
    d = delivery
    details = {
        "source": source,
        "pads_delivered": pad_list(d.pads),
        "pads_missing": str(len(d.missing)),
    }
    if d.stopped is not None:
        went_out = d.sent or not d.known
        return runner.delivery_stopped(d.stopped, d.onset, d.offset, details, went_out=went_out)
    fault = delivery_fault(d)
    return runner.delivered(
        d.onset,
        d.offset,
        details,
        fault=None if fault is None else fault.reason,
        link_fault=fault is not None and fault.link,
    )
