"""``latched``: a pad on from its sensor's press event to its release event (thesis 5.2.3),
at the pad's working amplitude."""

from __future__ import annotations

from collections.abc import Sequence

from psychotact.coding.types import Context, Drive, Frame, SensorEvent, contact_timeline, simplify
from psychotact.model.coding import Latched


def working_drives(ctx: Context, pads: frozenset[int]) -> dict[int, Drive]:
    drives = {}
    for pad in sorted(pads):
        d = ctx.working(pad)
        if d is not None:
            drives[pad] = d
    return drives


def encode(
    params: Latched, events: Sequence[SensorEvent], ctx: Context, end_s: float
) -> tuple[Frame, ...]:
    frames = [
        Frame(t, working_drives(ctx, ctx.pads_of(on))) for t, on, _ in contact_timeline(events)
    ]
    return simplify(frames, end_s)
