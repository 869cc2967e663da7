"""The marker stream's events and the clock pair that stamps them (pure).

Every marker is one JSON object (a string sample on ``psychotact-markers``) with at
least ``event``, ``task``, ``phase`` and ``trial``; its LSL time stamp is the session
clock time of the event, mapped through the clock pair recorded in the sidecar.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class Event(StrEnum):
    SESSION_START = "session_start"  # the run begins: its first effects (each resume too)
    PHASE_START = "phase_start"  # a phase's first trial is about to be presented
    STIMULUS_ON = "stimulus_on"  # the box acknowledged the first pad of a presentation
    STIMULUS_OFF = "stimulus_off"  # the box acknowledged the presentation's last pads off
    RESPONSE = "response"  # the answer was logged (its row is durable)
    PHASE_END = "phase_end"  # the phase's last row is written
    SESSION_END = "session_end"  # complete or aborted; nothing follows
    STOP = "stop"  # stimulation was stopped (emergency stop, pause, lost link)
    UNDO = "undo"  # the experimenter took the last answer back (its row is removed)


@dataclass(frozen=True)
class ClockPair:
    """One instant read on both clocks: session clock seconds and ``pylsl.local_clock()``.

    The LSL time of any session time ``t`` is ``lsl + (t - session)`` (both clocks are
    monotonic seconds; the session clock is refused when it runs faster than real time).
    """

    session: float
    lsl: float

    def to_lsl(self, t: float) -> float:
        return self.lsl + (t - self.session)

    def to_session(self, lsl_t: float) -> float:
        return self.session + (lsl_t - self.lsl)


def _cell(value: Any) -> Any:
    """JSON-friendly: enums as their value, sets as sorted lists."""
    if isinstance(value, StrEnum):
        return value.value
    if isinstance(value, frozenset | set):
        return sorted(value)
    return value


def marker(
    event: Event,
    *,
    task: str,
    phase: str | None,
    trial: int | None,
    t: float,
    **fields: Any,
) -> dict[str, Any]:
    """One marker's object; ``t`` is its session clock time (also its LSL stamp, mapped)."""
    out: dict[str, Any] = {
        "event": event.value,
        "task": task,
        "phase": _cell(phase),
        "trial": trial,
        "session_time": round(t, 6),
    }
    out.update({k: _cell(v) for k, v in fields.items()})
    return out


def encode(payload: Mapping[str, Any]) -> str:
    return json.dumps(payload, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def decode(text: str) -> dict[str, Any]:
    out = json.loads(text)
    if not isinstance(out, dict) or "event" not in out:
        raise ValueError(f"not a psychotact marker: {text[:80]!r}")
    return out
