"""Safety: the device grid and limits, the global and per-pad caps, the watchdog. Pure.

The stricter of (device limit, global cap, the pad's own cap) wins. Amplitudes are
never clipped silently: a value above the limit is refused with a reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from psychotact.errors import InputError
from psychotact.stim.profile import Limits

# Amplitudes within this of a limit count as equal to it (float noise, not current).
EPS_MA = 1e-6


class CapExceeded(InputError):
    """An amplitude above the device limit or a cap; nothing was sent."""


@dataclass(frozen=True)
class Caps:
    """The caps a driver enforces: one global cap and, optionally, one per pad (mA)."""

    global_cap_ma: float
    pad_caps_ma: Mapping[int, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, value in [("global cap", self.global_cap_ma), *self.pad_caps_ma.items()]:
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise InputError(f"{value!r} is not a cap in mA", where=f"caps: {name}")

    def cap_for(self, pad: int) -> float:
        return min(self.global_cap_ma, self.pad_caps_ma.get(pad, math.inf))


def amp_limit(pad: int, limits: Limits, caps: Caps) -> tuple[float, str]:
    """The highest amplitude allowed on a pad, and what sets it."""
    # The lowest of them; on a tie the first named (device, global, pad). On every pad of
    # every command twice (encoder and gate): no lists, no lambda.
    limit, what = limits.amp_max_ma, "device limit"
    if caps.global_cap_ma < limit:
        limit, what = caps.global_cap_ma, "global cap"
    pad_cap = caps.pad_caps_ma.get(pad)
    if pad_cap is not None and pad_cap < limit:
        limit, what = pad_cap, f"pad {pad} cap"
    return limit, what


def check_amp(pad: int, amp_ma: float, limits: Limits, caps: Caps) -> None:
    """Raise :class:`CapExceeded` unless 0 <= amp_ma <= the pad's limit."""
    if not (isinstance(amp_ma, int | float) and math.isfinite(amp_ma)):
        raise CapExceeded(f"{amp_ma!r} is not an amplitude in mA", where=f"pad {pad}")
    if amp_ma < 0:
        raise CapExceeded(f"{amp_ma} mA is negative", where=f"pad {pad}")
    limit, reason = amp_limit(pad, limits, caps)
    if amp_ma > limit + EPS_MA:
        raise CapExceeded(
            f"{amp_ma:g} mA is above the {reason} of {limit:g} mA", where=f"pad {pad}"
        )


def check_pad(pad: int, pad_count: int) -> None:
    if not (isinstance(pad, int) and 1 <= pad <= pad_count):
        raise InputError(f"no pad {pad!r} (pads are 1-{pad_count})", where="pad")


def check_width(width_us: int, limits: Limits) -> None:
    if not (isinstance(width_us, int) and limits.width_min_us <= width_us <= limits.width_max_us):
        raise InputError(
            f"pulse width {width_us!r} µs is outside {limits.width_min_us}-{limits.width_max_us} µs",
            where="width",
        )


def check_frequency(hz: int, limits: Limits) -> None:
    if not (isinstance(hz, int) and limits.freq_min_hz <= hz <= limits.freq_max_hz):
        raise InputError(
            f"frequency {hz!r} Hz is outside {limits.freq_min_hz}-{limits.freq_max_hz} Hz",
            where="frequency",
        )


@dataclass
class Watchdog:
    """Expires when ``feed`` has not been called for ``timeout_s`` (times from one clock)."""

    timeout_s: float
    last_feed: float = 0.0

    def feed(self, now: float) -> None:
        self.last_feed = now

    def expired(self, now: float) -> bool:
        return now - self.last_feed > self.timeout_s
