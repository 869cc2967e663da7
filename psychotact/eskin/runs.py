"""The fast detector's kernels: one run of steady or active samples at a time, exactly.

A *run* is a stretch of samples in which a channel stays steady or stays
active. Inside a run the state machine of ``psychotact.eskin.detector``
reduces to one sequential scan (``np.add.accumulate`` for the integral while
active, ``np.multiply.accumulate`` for the decay while steady), at most one
peak, and closed forms for the refractory counter, so a run costs a handful
of numpy calls however long it is, and rounds exactly like the scalar loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from psychotact.model.detector import DetectorSettings

# (sample index in the block, channel, contact after the peak)
Peak = tuple[int, int, bool]


@dataclass
class State:
    """Per-channel detector state between blocks (see the pseudocode in ``detector``)."""

    channels: int
    y: np.ndarray = field(init=False)
    x_int: np.ndarray = field(init=False)
    m: np.ndarray = field(init=False)
    skip: np.ndarray = field(init=False)
    active: np.ndarray = field(init=False)
    armed: np.ndarray = field(init=False)
    contact: np.ndarray = field(init=False)
    since: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        c = self.channels
        self.y, self.x_int, self.m = np.zeros(c), np.zeros(c), np.zeros(c)
        self.skip = np.zeros(c, np.int64)
        self.active = np.zeros(c, bool)
        self.armed = np.zeros(c, bool)
        self.contact = np.zeros(c, bool)
        self.since = np.zeros(c, np.int64)


def schmitt(enter: np.ndarray, leave: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """(channels, n): active[:, k] = enter[:, k] or (active[:, k-1] and not leave[:, k])."""
    n = enter.shape[1]
    if not prev.any() and not enter.any():
        return np.zeros_like(enter)
    events = enter | leave
    if not events.any():
        return np.repeat(prev[:, None], n, axis=1)
    idx = np.where(events, np.arange(n, dtype=np.int32)[None, :], -1)
    last = np.maximum.accumulate(idx, axis=1)
    rows = (np.arange(enter.shape[0], dtype=np.intp) * n)[:, None]
    latched = enter.ravel().take(np.maximum(last, 0) + rows)
    return np.where(last >= 0, latched, prev[:, None])


def steady_run(
    s: DetectorSettings,
    st: State,
    chans: np.ndarray,
    k0: int,
    k1: int,
    floor: np.ndarray,
    peaks: list[Peak],
) -> None:
    """Samples k0..k1 steady for every channel in ``chans``: decay, maybe one peak each."""
    length = k1 - k0
    c = 1.0 - 1.0 / s.beta
    x0, skip0, armed, m0 = st.x_int[chans], st.skip[chans], st.armed[chans], st.m[chans]
    fl = floor[chans]
    # Only the samples up to the pending peak and the flush to 0 need computing.
    with np.errstate(divide="ignore", invalid="ignore"):
        to_floor = np.log(np.where(x0 != 0.0, fl / np.abs(x0), 1.0)) / np.log(c)
    need = int(min(length, np.max(np.where(armed, skip0, 0) + np.maximum(to_floor, 0.0)) + 4))
    while True:
        factors = np.full((need + 1, len(chans)), c)
        factors[0] = x0
        xs = np.multiply.accumulate(factors, axis=0)[1:]
        mag = np.abs(xs)
        i = np.arange(need)[:, None]
        skips = np.maximum(skip0[None, :] - (i + 1), 0)
        cond = armed[None, :] & (skips == 0) & (mag < m0[None, :])
        hit = cond.any(axis=0)
        first = np.where(hit, cond.argmax(axis=0), length)
        # the flush may start once no peak is pending
        unarmed_from = np.where(armed, first + 1, 0)
        below = (mag < fl[None, :]) & (i >= unarmed_from[None, :])
        flushed = below.any(axis=0)
        if need == length or np.all(flushed | (xs[-1] == 0.0)):
            break
        need = min(length, 2 * need)
    x_end = np.where(flushed, 0.0, xs[-1])
    for j in np.flatnonzero(hit):
        ch, p = int(chans[j]), int(first[j])
        peaks.append((k0 + p, ch, bool(s.press_polarity * xs[p, j] > 0)))
    st.x_int[chans] = x_end
    st.skip[chans] = np.where(
        hit, np.maximum(s.skip_samples - (length - 1 - first), 0), np.maximum(skip0 - length, 0)
    )
    st.armed[chans] = armed & ~hit


def active_through(
    s: DetectorSettings, st: State, chans: np.ndarray, y: np.ndarray, peaks: list[Peak]
) -> None:
    """Channels active on every sample of the block: integrate, maybe one peak each."""
    n = y.shape[1]
    entry = ~st.active[chans]
    armed = st.armed[chans] | entry
    m0 = np.where(entry, 0.0, st.m[chans])
    skip0 = st.skip[chans]
    xs = np.add.accumulate(np.concatenate((st.x_int[chans][:, None], y), axis=1), axis=1)[:, 1:]
    mag = np.abs(xs)
    prev_max = np.maximum.accumulate(np.concatenate((m0[:, None], mag[:, :-1]), axis=1), axis=1)
    cond = armed[:, None] & (np.arange(1, n + 1)[None, :] >= skip0[:, None]) & (mag < prev_max)
    hit = cond.any(axis=1)
    first = np.where(hit, cond.argmax(axis=1), n)
    for j in np.flatnonzero(hit).tolist():
        peaks.append((int(first[j]), int(chans[j]), bool(s.press_polarity * xs[j, first[j]] > 0)))
    st.m[chans] = np.where(armed & ~hit, np.maximum(m0, mag.max(axis=1)), m0)
    st.x_int[chans] = xs[:, -1]
    st.skip[chans] = np.where(
        hit, np.maximum(s.skip_samples - (n - 1 - first), 0), np.maximum(skip0 - n, 0)
    )
    st.armed[chans] = armed & ~hit


def steady_one(
    s: DetectorSettings, st: State, ch: int, k0: int, k1: int, floor: float, peaks: list[Peak]
) -> None:
    """``steady_run`` for one channel, with scalar bookkeeping (the common case)."""
    length = k1 - k0
    c = 1.0 - 1.0 / s.beta
    x0, skip0, armed, m0 = (
        float(st.x_int[ch]),
        int(st.skip[ch]),
        bool(st.armed[ch]),
        float(st.m[ch]),
    )
    to_floor = math.log(floor / abs(x0)) / math.log(c) if x0 != 0.0 and floor > 0.0 else 0.0
    need = int(min(length, (skip0 if armed else 0) + max(to_floor, 0.0) + 4))
    while True:
        factors = np.full(need + 1, c)
        factors[0] = x0
        xs = np.multiply.accumulate(factors)[1:]
        mag = np.abs(xs)
        first = length
        if armed:
            p0 = max(skip0 - 1, 0)
            found = np.flatnonzero(mag[p0:] < m0)
            if len(found):
                first = p0 + int(found[0])
        unarmed_from = first + 1 if armed else 0
        # |X| never grows while steady, so the flush point is a binary search away
        flush_at = unarmed_from + int(np.searchsorted(-mag[unarmed_from:], -floor, side="right"))
        flushed = flush_at < need
        if need == length or flushed or xs[-1] == 0.0:
            break
        need = min(length, 2 * need)
    hit = first < length
    if hit:
        peaks.append((k0 + first, ch, bool(s.press_polarity * xs[first] > 0)))
        st.skip[ch] = max(s.skip_samples - (length - 1 - first), 0)
        st.armed[ch] = False
    else:
        st.skip[ch] = max(skip0 - length, 0)
    st.x_int[ch] = 0.0 if flushed else xs[-1]


def channel_runs(
    s: DetectorSettings,
    st: State,
    ch: int,
    y: np.ndarray,
    active: np.ndarray,
    floor: np.ndarray,
    peaks: list[Peak],
) -> None:
    """Every run of one channel in a block, in order (a channel that changes state)."""
    bounds = np.flatnonzero(active[1:] != active[:-1]) + 1
    starts = [0, *bounds.tolist()]
    ends = [*bounds.tolist(), len(y)]
    for k0, k1 in zip(starts, ends, strict=True):
        if not active[k0]:
            if st.x_int[ch] != 0.0 or st.armed[ch]:
                steady_one(s, st, ch, k0, k1, float(floor[ch]), peaks)
            else:
                st.skip[ch] = max(int(st.skip[ch]) - (k1 - k0), 0)
            continue
        if k0 > 0 or not st.active[ch]:
            st.armed[ch], st.m[ch] = True, 0.0
        length = k1 - k0
        xs = np.add.accumulate(np.concatenate(([st.x_int[ch]], y[k0:k1])))[1:]
        mag = np.abs(xs)
        skip0 = int(st.skip[ch])
        hit_at = -1
        if st.armed[ch]:
            prev_max = np.maximum.accumulate(np.concatenate(([st.m[ch]], mag[:-1])))
            skips_zero = np.arange(1, length + 1) >= skip0
            cond = skips_zero & (mag < prev_max)
            if cond.any():
                hit_at = int(cond.argmax())
                peaks.append((k0 + hit_at, ch, bool(s.press_polarity * xs[hit_at] > 0)))
                st.m[ch] = prev_max[hit_at]
                st.armed[ch] = False
            else:
                st.m[ch] = max(st.m[ch], mag.max())
        st.x_int[ch] = xs[-1]
        if hit_at >= 0:
            st.skip[ch] = max(s.skip_samples - (length - 1 - hit_at), 0)
        else:
            st.skip[ch] = max(skip0 - length, 0)
