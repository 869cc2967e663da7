"""Shared test inputs: a context on the default mapping, and event scripts."""

from __future__ import annotations

from psychotact.coding.types import Context, Frame, Grid, PadRange
from psychotact.model.default_mapping import default_mapping

MAPPING = default_mapping()


def context(
    working: float = 3.0,
    threshold: float = 1.0,
    cap: float = 10.0,
    width_us: int = 100,
    pads: set[int] | None = None,
) -> Context:
    ids = pads if pads is not None else set(MAPPING.driven_pads)
    ranges = {p: PadRange(threshold, working, cap) for p in ids}
    return Context(MAPPING, ranges, width_us, Grid())


def drives_at(frames: tuple[Frame, ...], t: float) -> dict[int, tuple[float, int]]:
    on: dict[int, tuple[float, int]] = {}
    for f in frames:
        if f.t > t:
            break
        on = {p: (d.amp_ma, d.width_us) for p, d in f.drives.items()}
    return on
