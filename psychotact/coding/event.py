"""``event``: the literal reading of thesis 5.2.1, a pad on while its sensor is active.

"Stimulation was enabled only when the sensor response crossed predefined thresholds
associated with ongoing contact changes, and it was kept off when the sensor output
remained within the non-active range." A piezo sensor is active during the press and the
release transients and quiet while the pressure is held, so its pads are on from the
transient's start (``SensorEvent.onset``) to its event, lengthened to at least
``burst_ms`` so that every event is felt, and off during a static hold.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from psychotact.coding.types import Context, Drive, Frame, SensorEvent, simplify
from psychotact.model.coding import Event

# a sensor's burst -> the drive of one of its pads (pad, event) -> Drive | None
PadDrive = Callable[[int, SensorEvent], "Drive | None"]


def bursts(events: Sequence[SensorEvent], burst_s: float) -> list[tuple[float, float, SensorEvent]]:
    """(on, off, event) per event: from the transient's start, at least ``burst_s`` long."""
    return [(e.start, max(e.t, e.start + burst_s), e) for e in sorted(events, key=lambda e: e.t)]


def burst_frames(
    events: Sequence[SensorEvent],
    ctx: Context,
    burst_s: float,
    end_s: float,
    drive: PadDrive | None = None,
) -> tuple[Frame, ...]:
    """The frames of overlapping bursts; a pad in several takes the strongest drive."""
    spans = bursts(events, burst_s)
    pick = drive or (lambda pad, _e: ctx.working(pad))
    cuts = sorted({t for a, b, _ in spans for t in (a, b)})
    by_start = sorted(range(len(spans)), key=lambda i: spans[i][0])
    frames: list[Frame] = []
    live: set[int] = set()
    k = 0
    for t in cuts:  # a sweep: spans join at their start, leave at their end
        while k < len(by_start) and spans[by_start[k]][0] <= t:
            live.add(by_start[k])
            k += 1
        live = {i for i in live if spans[i][1] > t}
        drives: dict[int, Drive] = {}
        for i in sorted(live):
            e = spans[i][2]
            for pad in sorted(ctx.pads_of([e.sensor])):
                d = pick(pad, e)
                if d is not None and (pad not in drives or _stronger(d, drives[pad])):
                    drives[pad] = d
        frames.append(Frame(t, drives))
    return simplify(frames, end_s)


def _stronger(a: Drive, b: Drive) -> bool:
    return (a.amp_ma * a.width_us) > (b.amp_ma * b.width_us)


def encode(
    params: Event, events: Sequence[SensorEvent], ctx: Context, end_s: float
) -> tuple[Frame, ...]:
    return burst_frames(events, ctx, params.burst_ms / 1000.0, end_s)
