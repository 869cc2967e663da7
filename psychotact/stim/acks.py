"""What the box acknowledged: the pad state confirmed by its replies, with times. Pure.

The driver's view of the device changes only when the box answers ``Re:[] ok`` to the
command that made the change (or when the driver stops knowing: a lost link, a failed
velec command, a reply nobody asked for). Each change of the pads it runs is one
:class:`Acknowledged` entry; a session judges delivery from these, not from the plan.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

from psychotact.stim.commands import PadDrive
from psychotact.stim.planner import DeviceView, settled_upto

KEEP = 10_000  # entries kept (a few hours of trials)


@dataclass(frozen=True)
class Acknowledged:
    """From ``t`` on, the box runs ``pads`` (as far as its replies say)."""

    t: float  # driver-clock time the confirming reply arrived
    pads: Mapping[int, PadDrive]  # pads stimulating (amp > 0); empty = nothing
    # Every wanted state up to this number (set_active's return) is settled: confirmed,
    # or superseded before it was sent (coalesced). Which pads ran, and when: ``pads``.
    seq: int
    # False: from ``t`` on what the box runs is not known (link lost, a velec command
    # failed, a reply answered nothing): ``pads`` is only what is still known for sure.
    known: bool = True


def is_known(view: DeviceView) -> bool:
    """Does the view say all the box may run? Not while stim is on (or may be) and a
    selected slot holds a definition nobody confirmed."""
    return not view.stim_on or not any(s.selected and s.unknown for s in view.slots.values())


class AckLog:
    """The driver's record of acknowledged states (called with the driver's lock held)."""

    def __init__(self) -> None:
        self.entries: deque[Acknowledged] = deque([Acknowledged(0.0, {}, 0)], maxlen=KEEP)
        self.count = 0  # entries appended so far: the current entry is number ``count``
        self.seq = 0
        # A command failed or a reply surprised us: its effect is unknown until a stim off
        # is acknowledged (the writer clears this then).
        self.doubt = False

    @property
    def last(self) -> Acknowledged:
        return self.entries[-1]

    def update(
        self,
        view: DeviceView,
        t: float,
        wanted: Mapping[int, PadDrive],
        since: Mapping[int, int],
        seq: int,
    ) -> Acknowledged | None:
        """The view changed (an ok, a stop, a loss): the new entry, if anything changed."""
        pads = view.active()
        known = is_known(view) and not self.doubt
        if known:
            self.seq = max(self.seq, settled_upto(view, wanted, since, seq))
        last = self.entries[-1]
        if dict(last.pads) == pads and last.known == known and last.seq == self.seq:
            return None
        entry = Acknowledged(t, pads, self.seq, known)
        self.entries.append(entry)
        self.count += 1
        return entry

    def since(self, t: float) -> list[Acknowledged]:
        """The entry in force at ``t`` and every later one."""
        out: list[Acknowledged] = []
        for entry in reversed(self.entries):
            out.append(entry)
            if entry.t <= t:
                break
        return out[::-1]
