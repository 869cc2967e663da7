"""``sequential`` (scanning, thesis 5.2.3): the active pads of each region fire in turn.

The pads ``latched`` would drive are grouped by region (of the sensor each pad maps
from). Time runs in slots of ``dwell_ms`` from the first contact; in each slot every
region with active pads drives the next of them (in pad order, round robin), and when
more regions are active than ``max_pads``, the regions take turns too: never more than
``max_pads`` pads at once.
"""

from __future__ import annotations

from collections.abc import Sequence

from psychotact.coding.latched import working_drives
from psychotact.coding.types import Context, Frame, SensorEvent, contact_timeline, region_of_pad
from psychotact.coding.types import simplify as _simplify
from psychotact.model.coding import Sequential


def _state_at(states: list[tuple[float, frozenset[int]]], t: float) -> frozenset[int]:
    on: frozenset[int] = frozenset()
    for when, pads in states:
        if when > t + 1e-9:
            break
        on = pads
    return on


def _turns(
    ctx: Context, active: frozenset[int], k: int, max_pads: int, turn: dict[object, int]
) -> list[int]:
    """Slot ``k``'s pads: the next active pad of each region, regions in turn."""
    regions: dict[object, list[int]] = {}
    for pad in sorted(active):
        regions.setdefault(region_of_pad(ctx.mapping, pad), []).append(pad)
    names = sorted(regions, key=str)
    if not names:
        return []
    start = k % len(names)
    chosen = []
    for name in (names[start:] + names[:start])[:max_pads]:
        pads = regions[name]
        chosen.append(pads[turn.get(name, 0) % len(pads)])
        turn[name] = turn.get(name, 0) + 1
    return chosen


def encode(
    params: Sequential, events: Sequence[SensorEvent], ctx: Context, end_s: float
) -> tuple[Frame, ...]:
    states = [
        (t, frozenset(working_drives(ctx, ctx.pads_of(on))))
        for t, on, _ in contact_timeline(events)
    ]
    if not states:
        return ()
    dwell = params.dwell_ms / 1000.0
    t0, t_last = states[0][0], states[-1][0]
    turn: dict[object, int] = {}  # region -> how many slots it has had
    frames: list[Frame] = []
    chosen: frozenset[int] = frozenset()
    changes = [t for t, _ in states]
    k, c = 0, 0
    while True:
        slot = t0 + k * dwell
        if c < len(changes) and changes[c] < slot - 1e-9:
            # a contact change inside a slot: released pads go off, no new turn
            t = changes[c]
            c += 1
            chosen = chosen & _state_at(states, t)
            frames.append(Frame(t, working_drives(ctx, chosen)))
            continue
        while c < len(changes) and abs(changes[c] - slot) <= 1e-9:
            c += 1  # a change at the slot boundary: the slot sees it
        active = _state_at(states, slot)
        if slot > t_last + 1e-9 and (not active or slot >= end_s):
            break  # all released, or held past the presentation's end
        chosen = frozenset(_turns(ctx, active, k, params.max_pads, turn))
        frames.append(Frame(slot, working_drives(ctx, chosen)))
        k += 1
    return _simplify(frames, end_s)
