"""The fast detector's kernels: runs of steady or active samples, many channels at once, exactly.

A *run* is a stretch of samples in which a channel stays steady or stays
active. Inside a run the state machine of ``psychotact.eskin.detector``
reduces to one sequential scan (``np.add.accumulate`` for the integral while
active, ``np.multiply.accumulate`` for the decay while steady), at most one
peak, and closed forms for the refractory counter, so it rounds exactly like
the scalar loop. A run needs the integral its channel's previous run ended
with, so the runs of a block go in waves: wave j is the j-th run of every
channel, computed together in one padded 2-D scan (a block has a handful of
waves however many channels are busy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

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


def transitions(
    enter: np.ndarray, leave: np.ndarray, prev: np.ndarray
) -> tuple[list[int], list[int], list[bool]]:
    """Where the Schmitt trigger flips: (channel, sample, turns active), by channel then sample.

    ``active[:, k] = enter[:, k] or (active[:, k-1] and not leave[:, k])``, and a sample
    never both enters and leaves (the band is inside the thresholds), so the state is
    the kind of the last sample that entered or left, and it can flip only where the
    kind changes: a few places per channel, found without a scan over every sample.
    """
    rows, n = enter.shape
    kind = np.empty((rows, n + 1), np.int8)  # 1 enters, -1 leaves, 0 neither
    kind[:, 0] = np.where(prev, 1, -1)  # the state before the block
    np.subtract(enter.view(np.int8), leave.view(np.int8), out=kind[:, 1:])
    ch, k = np.nonzero(kind[:, 1:] != kind[:, :-1])
    was = prev.tolist()
    out_ch: list[int] = []
    out_k: list[int] = []
    up: list[bool] = []
    row, state = -1, 0
    for c, kk, t in zip(ch.tolist(), k.tolist(), kind[ch, k + 1].tolist(), strict=True):
        if c != row:
            row, state = c, 1 if was[c] else -1
        if t and t != state:
            state = t
            out_ch.append(c)
            out_k.append(kk)
            up.append(t > 0)
    return out_ch, out_k, up


class Group(NamedTuple):
    """Runs of one kind, one per channel."""

    active: bool
    ch: np.ndarray
    k0: np.ndarray  # first sample
    length: np.ndarray
    span: int  # the longest
    whole: bool  # every run is the whole block


def waves(
    n: int, chans: np.ndarray, start: np.ndarray, tr_ch: list[int], tr_k: list[int]
) -> list[Group]:
    """The runs of ``chans`` in a block of ``n`` samples, in waves, as groups of one kind.

    ``chans``: the channels to integrate, every channel of ``tr_ch`` among them;
    ``start``: each channel's state before the block; it flips at each transition
    ``(tr_ch, tr_k)``. Wave j holds the j-th run of every channel, so a channel's runs
    come in order.
    """
    flips = np.zeros(len(start), bool)
    flips[tr_ch] = True
    plain = chans[~flips[chans]]
    a = start[plain]
    whole = [(True, plain[a]), (False, plain[~a])]
    # wave, active? -> channels, first samples, lengths (of the channels that flip)
    more: dict[tuple[int, bool], tuple[list[int], list[int], list[int]]] = {}
    was = start.tolist()
    i, count = 0, len(tr_ch)
    while i < count:
        c, state, k, w = tr_ch[i], was[tr_ch[i]], 0, 0
        while i < count and tr_ch[i] == c:
            if tr_k[i] > k:
                run = more.setdefault((w, state), ([], [], []))
                run[0].append(c)
                run[1].append(k)
                run[2].append(tr_k[i] - k)
                w += 1
            state, k, i = not state, tr_k[i], i + 1
        run = more.setdefault((w, state), ([], [], []))
        run[0].append(c)
        run[1].append(k)
        run[2].append(n - k)
    groups: list[Group] = []
    for kind, ch in whole:
        extra = more.pop((0, kind), None)
        m = len(ch)
        if extra is None:
            if m:
                groups.append(Group(kind, ch, np.zeros(m, np.intp), np.full(m, n), n, True))
            continue
        ch_x, k_x, len_x = (np.array(v, np.intp) for v in extra)
        groups.append(
            Group(
                kind,
                np.concatenate((ch, ch_x)),
                np.concatenate((np.zeros(m, np.intp), k_x)),
                np.concatenate((np.full(m, n), len_x)),
                n if m else max(extra[2]),
                False,
            )
        )
    for (_w, kind), (ch_l, k_l, len_l) in sorted(more.items()):
        ch_w, k_w, len_w = (np.array(v, np.intp) for v in (ch_l, k_l, len_l))
        groups.append(Group(kind, ch_w, k_w, len_w, max(len_l), False))
    return groups


def integrate(
    s: DetectorSettings,
    st: State,
    y: np.ndarray,
    groups: list[Group],
    floor: np.ndarray,
    peaks: list[Peak],
) -> None:
    """The integral and its peaks over every run, group by group; ``y`` is (channels, n)."""
    entering = ~st.active  # at the block's start
    flat = y.ravel()
    n = y.shape[1]
    for g in groups:
        active, ch, k0, length = g.active, g.ch, g.k0, g.length
        if len(ch) * g.span <= SCALAR_SAMPLES:
            for c, k, ln in zip(ch.tolist(), k0.tolist(), length.tolist(), strict=True):
                entry = active and (k > 0 or bool(entering[c]))
                one_run(s, st, c, k, ln, active, entry, y[c], float(floor[c]), peaks)
            continue
        if active:
            if g.whole:
                ys = y[ch]
                active_runs(s, st, ch, ys, k0, length, entering[ch], peaks)
            else:
                cols = np.arange(g.span)
                inside = cols < length[:, None]
                taken = flat.take((ch * n + k0)[:, None] + cols, mode="clip")
                # past a run's end: zeros, so the integral stays at its last value
                ys = np.where(inside, taken, 0.0)
                active_runs(s, st, ch, ys, k0, length, entering[ch] | (k0 > 0), peaks, inside)
            continue
        work = (st.x_int[ch] != 0.0) | st.armed[ch]
        if work.all():
            steady_runs(s, st, ch, k0, length, floor, peaks)
            continue
        if work.any():
            steady_runs(s, st, ch[work], k0[work], length[work], floor, peaks)
        idle = ~work
        st.skip[ch[idle]] = np.maximum(st.skip[ch[idle]] - length[idle], 0)


# a group of runs this small costs less sample by sample in Python than in numpy calls
SCALAR_SAMPLES = 48


def one_run(
    s: DetectorSettings,
    st: State,
    ch: int,
    k0: int,
    length: int,
    active: bool,
    entry: bool,
    y: np.ndarray,
    floor: float,
    peaks: list[Peak],
) -> None:
    """One run of one channel, sample by sample: the reference's arithmetic, exactly."""
    x, skip, armed, m = float(st.x_int[ch]), int(st.skip[ch]), bool(st.armed[ch]), float(st.m[ch])
    pol = s.press_polarity
    if active:
        if entry:
            armed, m = True, 0.0
        for i, v in enumerate(y[k0 : k0 + length].tolist()):
            if skip > 0:
                skip -= 1
            x = x + v
            mag = abs(x)
            if armed and skip == 0 and mag < m:
                peaks.append((k0 + i, ch, pol * x > 0))
                skip, armed = s.skip_samples, False
            if armed:
                m = max(m, mag)
    else:
        c = 1.0 - 1.0 / s.beta
        for i in range(length):
            if skip > 0:
                skip -= 1
            x = x * c
            if not armed and abs(x) < floor:
                x = 0.0
            if armed and skip == 0 and abs(x) < m:
                peaks.append((k0 + i, ch, pol * x > 0))
                skip, armed = s.skip_samples, False
            if x == 0.0 and not armed:  # nothing changes any more but the counter
                skip = max(skip - (length - 1 - i), 0)
                break
    st.x_int[ch], st.skip[ch], st.armed[ch], st.m[ch] = x, skip, armed, m


def active_runs(
    s: DetectorSettings,
    st: State,
    chans: np.ndarray,
    y: np.ndarray,
    k0: np.ndarray,
    length: np.ndarray,
    entry: np.ndarray,
    peaks: list[Peak],
    inside: np.ndarray | None = None,
) -> None:
    """One active run per channel, ``y[j]`` (zeros past its length): integrate, maybe a peak.

    ``inside``: which samples of ``y`` are in the runs (None: all of them).
    """
    m, span = y.shape
    cols = np.arange(span)
    ys = np.empty((m, span + 1))
    ys[:, 0] = st.x_int[chans]
    ys[:, 1:] = y
    xs = np.add.accumulate(ys, axis=1)[:, 1:]
    ends = np.arange(m), length - 1
    armed = st.armed[chans] | entry
    skip0 = st.skip[chans]
    st.x_int[chans] = xs[ends]
    st.skip[chans] = np.maximum(skip0 - length, 0)
    if not armed.any():
        return
    mag = np.abs(xs)
    m0 = np.where(entry, 0.0, st.m[chans])
    ys[:, 0] = m0
    ys[:, 1:] = mag
    prev_max = np.maximum.accumulate(ys[:, :-1], axis=1)  # M before each sample
    cond = mag < prev_max
    if inside is not None:
        cond &= inside
    cond &= cols + 1 >= skip0[:, None]
    cond &= armed[:, None]
    first = cond.argmax(axis=1)
    hit = cond[np.arange(m), first]
    for j in np.flatnonzero(hit).tolist():
        p = int(first[j])
        peaks.append((int(k0[j]) + p, int(chans[j]), bool(s.press_polarity * xs[j, p] > 0)))
    # after a peak M no longer matters: it is reset when the channel is next armed
    st.m[chans] = np.maximum(prev_max[ends], mag[ends])
    if hit.any():
        h = chans[hit]
        st.skip[h] = np.maximum(s.skip_samples - (length[hit] - 1 - first[hit]), 0)
    st.armed[chans] = armed & ~hit


def steady_runs(
    s: DetectorSettings,
    st: State,
    chans: np.ndarray,
    k0: np.ndarray,
    length: np.ndarray,
    floor: np.ndarray,
    peaks: list[Peak],
) -> None:
    """One steady run per channel, ``length`` samples from ``k0``: decay, maybe one peak each.

    ``|X|`` never grows while steady (it is multiplied by ``1 - 1/beta`` < 1), so ``M``
    stays as it was, the peak is the first sample out of the refractory with ``|X| < M``
    and the flush the first one after it with ``|X|`` below the floor: counts, not
    searches. Only the samples up to both are computed; past them X is 0 or decays on.
    """
    m, span = len(chans), int(length.max())
    c = 1.0 - 1.0 / s.beta
    x0, skip0, armed = st.x_int[chans], st.skip[chans], st.armed[chans]
    fl = floor[chans]
    any_armed = bool(armed.any())
    if s.floor_scale > 0.0:
        ratio = float(np.max(np.abs(x0) / fl))
        to_floor = math.log(ratio) / -math.log(c) if ratio > 1.0 else 0.0
    else:
        to_floor = float(span)
    wait = int(skip0[armed].max()) if any_armed else 0
    need = int(min(span, wait + to_floor + 4))
    rows = np.arange(m)
    while True:
        factors = np.full((m, need + 1), c)
        factors[:, 0] = x0
        xs = np.multiply.accumulate(factors, axis=1)[:, 1:]
        mag = np.abs(xs)
        last = np.minimum(length, need) - 1  # the last sample computed, per run
        unarmed_from: np.ndarray | int
        if any_armed:
            below_m = (mag >= st.m[chans][:, None]).sum(axis=1)  # |X| < M from here on
            first = np.maximum(np.maximum(skip0 - 1, 0), below_m)
            hit = armed & (first <= last)
            unarmed_from = np.where(armed, np.where(hit, first + 1, need), 0)
        else:
            hit, unarmed_from = None, 0
        flushed = (mag[rows, last] < fl) & (last >= unarmed_from)
        if need == span or np.all(flushed | (length <= need) | (xs[:, -1] == 0.0)):
            break
        need = min(span, 2 * need)
    st.x_int[chans] = np.where(flushed, 0.0, xs[rows, last])
    st.skip[chans] = np.maximum(skip0 - length, 0)
    if hit is not None and hit.any():
        for j in np.flatnonzero(hit).tolist():
            p = int(first[j])
            peaks.append((int(k0[j]) + p, int(chans[j]), bool(s.press_polarity * xs[j, p] > 0)))
        h = chans[hit]
        st.skip[h] = np.maximum(s.skip_samples - (length[hit] - 1 - first[hit]), 0)
        st.armed[h] = False


# (T1, T2, deadband low, deadband high, floor) of one channel, as Python floats
ChannelLimits = tuple[float, float, float, float, float]

# a block with at most this many (channel, sample) pairs to look at costs less channel by
# channel in Python (~0.2 us a sample) than in waves of numpy calls (~0.3 ms a busy block)
SHORT_BLOCK = 1500


def short_block(
    s: DetectorSettings,
    st: State,
    y: np.ndarray,
    chans: np.ndarray,
    limits: list[ChannelLimits],
    peaks: list[Peak],
) -> None:
    """The whole block of each of ``chans``, sample by sample: the reference's state machine
    (the Schmitt trigger, the integral, its peaks), with its arithmetic, exactly.

    ``y``: (channels, n). ``chans``: every channel that is active, armed, still decaying or
    crosses T1/T2 in the block; every other channel only counts its refractory down (here
    too). Peaks come by channel, then sample.
    """
    c = 1.0 - 1.0 / s.beta
    pol, refractory = s.press_polarity, s.skip_samples
    rows = y[chans].tolist()
    xs, skips, armeds, ms, actives = (
        a[chans].tolist() for a in (st.x_int, st.skip, st.armed, st.m, st.active)
    )
    # the others' refractory counts down; ``chans``' is written back below
    np.maximum(np.subtract(st.skip, y.shape[1], out=st.skip), 0, out=st.skip)
    for j, ch in enumerate(chans.tolist()):
        t1, t2, lo, hi, floor = limits[ch]
        x, skip, armed, m, active = xs[j], skips[j], armeds[j], ms[j], actives[j]
        for k, v in enumerate(rows[j]):
            if skip > 0:
                skip -= 1
            if active:
                if lo <= v <= hi:
                    active = False
            elif v > t1 or v < t2:
                active, armed, m = True, True, 0.0
            if active:
                x = x + v
            else:
                x = x * c
                if not armed and abs(x) < floor:
                    x = 0.0
            if armed:
                mag = abs(x)
                if skip == 0 and mag < m:  # |X| just passed its peak
                    peaks.append((k, ch, pol * x > 0))
                    skip, armed = refractory, False
                elif mag > m:  # max(m, mag)
                    m = mag
        xs[j], skips[j], armeds[j], ms[j], actives[j] = x, skip, armed, m, active
    st.x_int[chans], st.skip[chans], st.armed[chans] = xs, skips, armeds
    st.m[chans], st.active[chans] = ms, actives
