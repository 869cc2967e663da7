"""The least time the wire allows for each pad-state update. Pure.

An update's own time (``alone``) is that of the commands it needs, planned from the state
the previous update left: for each command its bytes at the profile's baud plus the box's
reply turnaround (the protocol reads every reply before the next command, so each command
costs its turnaround). An update that comes while the previous one's own commands would
still be on the wire, had they gone out the moment it came, waits for what is left of
them: bytes already sent cannot be recalled. So ``floor[k] = left[k] + alone[k]`` with
``left[k] = max(0, t[k-1] + alone[k-1] - t[k])``.

The floor depends on the workload and the encoding only, never on what the driver did:
a driver that sends longer commands cannot raise its own floor. When changes come faster
than the wire can carry them alone (``utilisation`` > 1) no sender reaches it: some
change waits for more than one earlier change, and only coalescing keeps up at all.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence


def floors(times: Sequence[float], alone_s: Sequence[float]) -> list[float]:
    """Per update (at ``times[k]``, its own commands taking ``alone_s[k]``): its floor."""
    if len(times) != len(alone_s):
        raise ValueError("one alone time per update")
    out: list[float] = []
    for k, (t, own) in enumerate(zip(times, alone_s, strict=True)):
        left = max(0.0, times[k - 1] + alone_s[k - 1] - t) if k else 0.0
        out.append(left + own)
    return out


def utilisation(times: Sequence[float], alone_s: Sequence[float]) -> float:
    """The wire's load were every update sent alone: busy time over the workload's span."""
    span = times[-1] - times[0] if len(times) > 1 else 0.0
    return sum(alone_s) / span if span > 0 else float("inf")


def first_at_or_after(seqs: Sequence[int], times: Sequence[float], seq: int) -> float:
    """The time of the first record whose seq is >= ``seq`` (``seqs`` ascending), or inf."""
    i = bisect.bisect_left(seqs, seq)
    return times[i] if i < len(times) else float("inf")


def command_on_wire(
    ends: Sequence[float], wire: Sequence[tuple[float, float]], written_at: float
) -> tuple[float, float]:
    """(first byte, last byte) of the command written last by ``written_at`` (``wire``:
    per command in order, ``ends`` their last bytes); (``written_at``, same) if none was."""
    i = bisect.bisect_right(ends, written_at) - 1
    return wire[i] if i >= 0 else (written_at, written_at)
