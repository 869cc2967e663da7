"""Scheme name -> its encoder."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from psychotact.coding import event, intensity, latched, regional, sequential
from psychotact.coding.types import Context, Frame, SensorEvent
from psychotact.model.coding import Coding, Intensity

Encoder = Callable[[Any, Sequence[SensorEvent], Context, float], tuple[Frame, ...]]

ENCODERS: dict[str, Encoder] = {
    "latched": latched.encode,
    "event": event.encode,
    "intensity": intensity.encode,
    "sequential": sequential.encode,
    "regional": regional.encode,
}


def encode(
    coding: Coding, events: Sequence[SensorEvent], ctx: Context, end_s: float
) -> tuple[Frame, ...]:
    """The pad drive over a presentation: frames from its start, the last one all off."""
    return ENCODERS[coding.scheme](coding, events, ctx, end_s)


def live_capable(coding: Coding) -> bool:
    """Whether the drive depends only on the contacts now (no timers): the live loop,
    which runs on contact changes, can code it."""
    if isinstance(coding, Intensity):
        return coding.base == "latched"
    return coding.scheme in ("latched", "regional")
