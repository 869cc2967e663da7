"""Was a trial delivered as planned? Judged from what the stimulator acknowledged (pure).

A planned stimulus is the set of pads the presentation meant to drive (those with a
working amplitude); the acknowledged one is the set the box confirmed running at some
point of the presentation. Any difference (a pad missing, a pad not planned, nothing
at all) makes the trial invalid: the subject did not feel what the log would claim.
"""

from __future__ import annotations

from collections.abc import Iterable

# After this many trials in a row not delivered as planned, the link is not fit for the
# session (a box dropping commands, a link too slow for --speed): stop, do not loop.
MAX_UNDELIVERED_IN_A_ROW = 3


def _pads(pads: Iterable[int]) -> str:
    """``1-8,17,20-22``: runs of neighbouring pad numbers as ranges."""
    runs: list[list[int]] = []
    for pad in sorted(pads):
        if runs and pad == runs[-1][-1] + 1:
            runs[-1].append(pad)
        else:
            runs.append([pad])
    return ",".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ",".join(map(str, r)) for r in runs)


def delivery_fault(
    planned: frozenset[int], acknowledged: frozenset[int], known: bool = True
) -> str | None:
    """Why the delivery differs from the plan, or None when it matches (or nothing was planned).

    ``known=False``: for part of the presentation the box's state was not known (a failed
    command, a reply that answered nothing): it cannot count as delivered."""
    if not planned:
        return None  # nothing drivable: not a delivery fault (the warning says so)
    if not known:
        return "what the stimulator ran is not known (a command failed or a reply was lost)"
    if not acknowledged:
        return "nothing acknowledged by the stimulator"
    parts = []
    missing, extra = planned - acknowledged, acknowledged - planned
    if missing:
        parts.append(f"pads {_pads(missing)} not acknowledged")
    if extra:
        parts.append(f"pads {_pads(extra)} acknowledged but not planned")
    return "; ".join(parts) or None
