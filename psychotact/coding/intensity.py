"""``intensity``: hybrid spatial-intensity coding (thesis 5.2.3, "amplitude, pulse width or
burst duration carrying contact strength or hardness").

Which pads are on follows ``latched`` or ``event`` (``base``). How strongly: the sensor's
contact strength (its transient's peak over its threshold, 1 at detection) mapped
linearly onto [0, 1] up to ``full_scale``, then either onto the pad's calibrated range
[threshold, working amplitude] (``carrier = "amplitude"``) or onto the pulse width from
the protocol's width to ``width_max_us`` at the working amplitude (``carrier = "width"``).
A pad driven by several sensors takes the strongest. Every value is on the device grid,
at or below the pad's ceiling (device limit, global cap, pad cap).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from psychotact.coding.event import burst_frames
from psychotact.coding.types import Context, Drive, Frame, SensorEvent, contact_timeline, simplify
from psychotact.model.coding import Intensity


def level(strength: float, full_scale: float) -> float:
    """Contact strength -> [0, 1]: 0 at the detection threshold, 1 at ``full_scale``."""
    if not math.isfinite(strength):
        return 1.0 if strength > 0 else 0.0
    return min(1.0, max(0.0, (strength - 1.0) / (full_scale - 1.0)))


def amplitude(ctx: Context, pad: int, x: float) -> float:
    """``x`` in [0, 1] onto [threshold, working] on the grid, never outside it (when the
    grid has a step inside the range; else the working amplitude)."""
    r = ctx.ranges[pad]
    lo, hi = min(r.threshold_ma, r.working_ma), r.working_ma
    step = ctx.grid.amp_step_ma
    lo_q = math.ceil(lo / step - 1e-6) * step
    hi_q = math.floor(hi / step + 1e-6) * step
    if lo_q > hi_q + 1e-9:
        return hi
    return min(hi_q, lo_q + math.floor((x * (hi_q - lo_q)) / step + 1e-6) * step)


def width(ctx: Context, params: Intensity, x: float) -> int:
    g = ctx.grid
    lo = ctx.width_us
    hi = max(lo, min(params.width_max_us, g.width_max_us))
    return int(lo + math.floor(x * (hi - lo) / g.width_step_us + 1e-6) * g.width_step_us)


def pad_drive(ctx: Context, params: Intensity, pad: int, strength: float) -> Drive | None:
    if pad not in ctx.ranges:
        return None
    x = level(strength, params.full_scale)
    if params.carrier == "width":
        return ctx.drive(pad, ctx.ranges[pad].working_ma, width(ctx, params, x))
    return ctx.drive(pad, amplitude(ctx, pad, x))


def encode(
    params: Intensity, events: Sequence[SensorEvent], ctx: Context, end_s: float
) -> tuple[Frame, ...]:
    if params.base == "event":
        return burst_frames(
            events,
            ctx,
            params.burst_ms / 1000.0,
            end_s,
            lambda pad, e: pad_drive(ctx, params, pad, e.strength),
        )
    frames = []
    memo: dict[tuple[int, float], Drive | None] = {}
    for t, _on, strengths in contact_timeline(events):
        frames.append(Frame(t, state_drives(ctx, params, strengths, memo)))
    return simplify(frames, end_s)


def state_drives(
    ctx: Context,
    params: Intensity,
    strengths: dict[int, float],
    memo: dict[tuple[int, float], Drive | None] | None = None,
) -> dict[int, Drive]:
    """The drives for sensors in contact (sensor -> press strength): the latched base."""
    memo = {} if memo is None else memo
    best: dict[int, float] = {}
    for s, k in strengths.items():
        for pad in ctx.pads_of([s]):
            best[pad] = max(best.get(pad, 0.0), k)
    drives = {}
    for pad in sorted(best):
        key = (pad, best[pad])
        if key not in memo:
            memo[key] = pad_drive(ctx, params, pad, best[pad])
        d = memo[key]
        if d is not None:
            drives[pad] = d
    return drives
