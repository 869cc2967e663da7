"""Numbers on the device grid, written with '.' whatever the locale.

Formatting goes through integers only, so no locale setting can change a byte.
"""

from __future__ import annotations

import math
from decimal import Decimal
from functools import lru_cache

from psychotact.stim.profile import Limits


@lru_cache(maxsize=64)  # on every amplitude of every command: the step rarely changes
def _decimals(step: float) -> int:
    exponent = Decimal(repr(step)).normalize().as_tuple().exponent
    return max(0, -int(exponent))


def quantise_amp(amp_ma: float, limits: Limits) -> int:
    """Amplitude in grid steps, rounded down (never above what was asked)."""
    return math.floor(amp_ma / limits.amp_step_ma + 1e-6)


def amp_from_steps(steps: int, limits: Limits) -> float:
    return round(steps * limits.amp_step_ma, _decimals(limits.amp_step_ma))


def format_amp(amp_ma: float, limits: Limits) -> str:
    """``2.5``, ``10.0``, ``0.0``: quantised down to the step; at least one decimal."""
    dec = max(1, _decimals(limits.amp_step_ma))
    scaled = round(quantise_amp(amp_ma, limits) * limits.amp_step_ma * 10**dec)
    whole, frac = divmod(scaled, 10**dec)
    return f"{whole:d}.{frac:0{dec}d}"


def quantise_width(width_us: int, limits: Limits) -> int:
    """Width rounded down to the step, never below the minimum."""
    step = limits.width_step_us
    return max(limits.width_min_us, (int(width_us) // step) * step)
