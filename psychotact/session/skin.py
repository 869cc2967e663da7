"""What reaches the skin, as the simulated subject feels it (pure, given a random source).

A presentation arrives as pad-state changes (``PadChange``: pads, and per pad the
amplitude and width when the coding set them; otherwise the pad's working amplitude at
the protocol's width). Felt are only pulses: the stimulator pulses every pad at the
protocol's frequency on one pulse clock, so a pad is first felt at the first pulse after
it is switched on, and a burst with no pulse in it is not felt at all. Every time is taken
from the stimulus's own first felt pulse: when the trial began is not on the skin.

A pad's intensity is its charge per pulse relative to its threshold, on a scale where 0 is
the threshold and 1 the working amplitude (calibrated to feel alike on every pad); below
threshold a pad is not felt. The percept (:class:`Percept`) is

* ``map``: where, as a blurred map over the forearm's pads, each electrode's pattern
  mislocated together by the forearm's localization error;
* ``log_count``: how many places (Weber-noisy);
* ``log_spread``: first to last felt onset; ``log_duration``: how long a pad is felt,
  on average; ``log_total``: first onset to last offset (Weber-noisy durations, onsets
  jittered by the temporal resolution);
* ``level``: how strong, on average (Weber-noisy).

``noise`` scales every noise (0: the noiseless percept, for imagined templates).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from psychotact.model.forearm import ELECTRODE_NAMES, N_PADS, pad_position
from psychotact.session.coding import REHEARSAL_THRESHOLD_SHARE
from psychotact.session.plan import PadChange
from psychotact.session.subject_model import SubjectParameters

# Electrode offsets (in pad pitches) along one strip of forearm: volar V1|V2, then, far
# round the arm, dorsal D1|D2.
_ELECTRODE_X = {"V1": 0.0, "V2": 4.5, "D1": 14.0, "D2": 18.5}
SCALARS = ("log_count", "log_spread", "log_duration", "log_total", "level")


@dataclass(frozen=True)
class Skin:
    """The subject's pads: threshold and working amplitude (mA at ``width_us``)."""

    thresholds_ma: Mapping[int, float]
    working_ma: Mapping[int, float]
    width_us: int = 100
    frequency_hz: float = 30.0

    def level(self, pad: int, amp_ma: float | None, width_us: int | None) -> float:
        """0 at threshold, 1 at the working amplitude; below 0: not felt."""
        if amp_ma is None:
            return 1.0
        work = self.working_ma.get(pad)
        thr = self.thresholds_ma.get(pad, REHEARSAL_THRESHOLD_SHARE * work if work else None)
        if not thr or not work:
            return 1.0
        ratio = amp_ma * (width_us or self.width_us) / (thr * self.width_us)
        if ratio < 1.0 - 1e-9:
            return -1.0
        top = work / thr
        return math.log(ratio) / math.log(top) if top > 1.0 + 1e-9 else 1.0

    def level_noise(self, weber: float) -> float:
        """A Weber fraction of charge, on the 0-1 level scale (the typical pad's)."""
        tops = [w / t for p, w in self.working_ma.items() if (t := self.thresholds_ma.get(p))]
        top = float(np.median(tops)) if tops else 2.0
        return weber / math.log(top) if top > 1.0 + 1e-9 else weber


@dataclass
class Percept:
    map: np.ndarray  # (N_PADS,), unit length (zeros when nothing was felt)
    log_count: float
    log_spread: float
    log_duration: float
    log_total: float
    level: float
    felt: bool

    def scalars(self) -> np.ndarray:
        return np.array([getattr(self, k) for k in SCALARS])


def _positions() -> np.ndarray:
    out = []
    for pad in range(1, N_PADS + 1):
        name, row, col = pad_position(pad)
        out.append((_ELECTRODE_X[name] + col, float(row)))
    return np.array(out)


POSITIONS = _positions()
_ELECTRODE_OF = np.array([ELECTRODE_NAMES.index(pad_position(p)[0]) for p in range(1, N_PADS + 1)])


def felt_intervals(
    changes: Sequence[PadChange], skin: Skin
) -> dict[int, list[tuple[float, float, float]]]:
    """pad -> [(on, off, level)] of the delivered states (felt or not yet judged)."""
    out: dict[int, list[tuple[float, float, float]]] = {}
    open_at: dict[int, tuple[float, float]] = {}
    ordered = sorted(changes, key=lambda c: c.t)
    memo: dict[tuple[int, float, int], float] = {}
    for c in ordered:
        now = dict.fromkeys(c.pads, 1.0)  # no levels: each pad's working amplitude
        for key in c.levels:
            if key not in memo:
                memo[key] = skin.level(*key)
            now[key[0]] = memo[key]
        for p in [p for p, (_, lv) in open_at.items() if now.get(p) != lv]:
            t0, lv = open_at.pop(p)
            out.setdefault(p, []).append((t0, c.t, lv))
        for p, lv in now.items():
            if p not in open_at:
                open_at[p] = (c.t, lv)
    end = ordered[-1].t if ordered else 0.0
    for p, (t0, lv) in open_at.items():
        out.setdefault(p, []).append((t0, max(end, t0), lv))
    return out


def perceive(
    changes: Sequence[PadChange],
    skin: Skin,
    params: SubjectParameters,
    rng: np.random.Generator,
    noise: float = 1.0,
) -> Percept:
    period = 1.0 / skin.frequency_hz
    intervals = felt_intervals(changes, skin)
    # the pulse clock's phase against the stimulus's first switch-on (random: the box's
    # clock runs on its own), so nothing depends on when the stimulus began
    starts = [on for ivs in intervals.values() for on, _, lv in ivs if lv >= 0]
    phase = (min(starts) if starts else 0.0) + (
        float(rng.uniform(0.0, period)) if noise > 0 else 0.0
    )
    onsets: dict[int, float] = {}
    felt_s: dict[int, float] = {}
    level: dict[int, float] = {}
    last_off = -math.inf
    for pad, ivs in intervals.items():
        for on, off, lv in ivs:
            if lv < 0:
                continue
            first = math.ceil((on - phase) / period - 1e-9) * period + phase
            if first >= off:  # no pulse while it was on: not felt
                continue
            pulses = math.floor((off - first) / period - 1e-9) + 1
            onsets[pad] = min(onsets.get(pad, math.inf), first)
            felt_s[pad] = felt_s.get(pad, 0.0) + pulses * period
            level[pad] = max(level.get(pad, 0.0), lv)
            last_off = max(last_off, first + pulses * period)
    if not onsets:
        return Percept(np.zeros(N_PADS), 0.0, 0.0, 0.0, 0.0, 0.0, felt=False)

    def jitter(sd: float, size: int | None = None) -> np.ndarray | float:
        if noise <= 0:
            return np.zeros(size) if size else 0.0
        return rng.normal(0.0, sd * noise, size)

    pads = np.array(sorted(onsets))
    times = np.array([onsets[p] for p in pads]) + jitter(params.temporal_jitter_s, len(pads))
    t0 = float(times.min())
    floor = params.simultaneity_s
    spread = float(times.max()) - t0
    duration = float(np.mean([felt_s[p] for p in pads]))
    total = last_off - t0
    w = np.array([max(level[p], 0.05) for p in pads])
    # where: each electrode's pattern mislocated together, each pad's sensation blurred
    shift = np.zeros((len(ELECTRODE_NAMES), 2))
    if noise > 0:
        sd = params.localization_sd_mm / params.pad_pitch_mm * noise
        shift = rng.normal(0.0, sd, shift.shape)
    felt_at = POSITIONS[pads - 1] + shift[_ELECTRODE_OF[pads - 1]]
    b = params.blur_sd_mm / params.pad_pitch_mm
    d2 = ((POSITIONS[:, None, :] - felt_at[None, :, :]) ** 2).sum(-1)
    m = np.exp(-d2 / (2 * b * b)) @ w
    m /= float(np.linalg.norm(m)) or 1.0
    wd = params.weber_duration
    return Percept(
        map=m,
        log_count=math.log(len(pads)) + float(jitter(params.weber_numerosity)),
        log_spread=math.log(spread + floor) + float(jitter(wd)),
        log_duration=math.log(duration + floor) + float(jitter(wd)),
        log_total=math.log(total + floor) + float(jitter(wd)),
        level=float(np.mean(w)) + float(jitter(skin.level_noise(params.weber_intensity))),
        felt=True,
    )


def scalar_noise(skin: Skin, params: SubjectParameters) -> np.ndarray:
    """The perceptual noise (SD) of each scalar feature, as the subject knows it."""
    wd = params.weber_duration
    return np.array([params.weber_numerosity, wd, wd, wd, skin.level_noise(params.weber_intensity)])
