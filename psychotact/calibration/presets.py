"""Named calibration presets: the classic method of limits, and a fast one.

*classic* is the plain method of limits the thesis names (5.3: "the sensation threshold
was determined for each of the 62 pads using the methods of limits by varying the pulse
amplitude"). The thesis gives no series count, step or starting level: four series,
ascending from 0.5 mA and descending from 1 mA above the threshold found so far, in
0.2 mA steps, are psychotact's choices (textbook values), not the thesis's.

*fast* keeps the method (alternating ascending and descending series, each
ending at its transition point) but spends its presentations near the
threshold: one ascending and one descending series, started a little below
and above a seed. The seed is an already-calibrated neighbouring pad (or an
earlier calibration of this pad, shifted by how this session differs); when
nothing is known yet, a coarse 0.6 mA ascending walk finds the neighbourhood.
Two transitions more than 0.6 mA apart (a lapse or a false alarm) earn a
third series; a walk still unfelt 0.8 mA above its start rises in coarse
steps, so a pad with poor contact reaches its cap in a few pulses.
"""

from __future__ import annotations

from psychotact.calibration.limits import LimitsSettings
from psychotact.errors import InputError

PRESETS: dict[str, LimitsSettings] = {
    "classic": LimitsSettings(
        series=4,
        step_ma=0.2,
        ascending_start_ma=0.5,
        descending_offset_ma=1.0,
    ),
    "fast": LimitsSettings(
        series=2,
        step_ma=0.2,
        ascending_start_ma=0.5,
        seeded=True,
        seed_margin_ma=0.1,
        coarse_step_ma=0.6,
        agreement_ma=0.6,
        max_series=3,
        far_ma=0.8,
    ),
}
DEFAULT_PRESET = "classic"


def preset(name: str) -> LimitsSettings:
    try:
        return PRESETS[name]
    except KeyError:
        raise InputError(
            f"no calibration preset {name!r} (presets: {', '.join(PRESETS)})"
        ) from None
