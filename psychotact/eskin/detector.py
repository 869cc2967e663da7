"""Chapter-5 contact detection, per sensor, vectorised over 64 channels (the fast one).

The algorithm (thesis 5.2.2), per channel, one sample at a time. Phases:

1. **Offset**: the first ``init_samples`` samples; their mean is the DC offset.
2. **Baseline** ("hands off"): the next ``baseline_samples`` (N) samples are
   offset-corrected and EMA-filtered, ``y = a*x + (1-a)*y`` (the EMA starts
   at 0 here); ``T1 = alpha_th*|max y|``, ``T2 = -alpha_th*|min y|``, each at
   least ``min_threshold_v`` away from 0 (a dead, noiseless channel would
   otherwise trigger on its first bit of noise). The std of ``y`` is the
   sensor's noise level.
3. **Detection**, every sample:

   ```
   y = a*(x - offset) + (1-a)*y
   if skip > 0: skip -= 1
   if active and deadband_scale*T2 <= y <= deadband_scale*T1: active = False
   elif not active and (y > T1 or y < T2): active = True; armed = True; M = 0
   if active: X = X + y
   else:      X = X * (1 - 1/beta); if not armed and |X| < floor: X = 0
   if armed and skip == 0 and |X| < M:          # |X| just passed its peak
       contact = polarity*X > 0; skip = skip_samples; armed = False
   if armed: M = max(M, |X|)
   if contact for max_contact_s: contact = False
   ```

Choices where the thesis is vague, and why:

* **Deadband** ("broader limits based on scaled values of T1 and T2"): the
  band ``[deadband_scale*T2, deadband_scale*T1]`` (0.5 by default). A channel
  becomes active beyond T1/T2 and only returns to steady inside this narrower
  band, a Schmitt trigger: noise riding on a transient near T1 cannot toggle
  the state, and the integral covers the whole transient.
* **Decay** ``X - X/beta`` is applied on every steady sample, written as
  ``X*(1 - 1/beta)`` (the same number up to rounding; one multiplication, so
  the fast and the reference implementations round identically). Once no
  peak is pending and ``|X|`` falls below ``floor_scale*min(T1, |T2|)``, X is
  set to 0: "gradually resetting the cumulative signal to zero".
* **Peaks to a binary contact.** A piezo sensor answers pressure *changes*:
  a transient of one sign at press and of the other at release, nothing while
  the pressure is held. So a peak of ``|X|`` is an *event*, and the contact
  state is latched: a peak with ``X`` of the press polarity switches the
  sensor's contact on, a peak of the other sign switches it off. The peak is
  taken when ``|X|`` first falls below its running maximum, which happens
  when the transient ends (decay) or reverses; ``skip_samples`` then
  suppresses peaks from the ringing after it. A latched contact that never
  sees its release is dropped after ``max_contact_s`` (a safety net: a stuck
  contact would keep a pad stimulating).

The fast implementation is exact, not approximate: the EMA runs in
``scipy.signal.lfilter`` (the same two roundings per sample as the scalar
formula), the steady/active state is a vectorised Schmitt trigger, and
``X`` is integrated run by run with ``np.add.accumulate`` and
``np.multiply.accumulate`` (sequential, so rounded exactly like the loop).
``psychotact.eskin.reference`` is the plain loop; tests check that both give
the same contacts sample for sample, in blocks of any size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.signal import lfilter

from psychotact.eskin.frames import N_CHANNELS, SAMPLE_RATE_HZ

EVENT_DTYPE = np.dtype([("sample", "<i8"), ("sensor", "u1"), ("contact", "?")])


class DetectorSettings(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    alpha: float = Field(
        default=0.09, gt=0.0, le=1.0, description="EMA factor (about 30 Hz at 2 kHz)"
    )
    alpha_th: float = Field(
        default=7.0, gt=0.0, description="threshold gain on the baseline extremes"
    )
    beta: float = Field(default=10.0, gt=1.0, description="decay of the integral while steady")
    skip_samples: int = Field(default=100, ge=0, description="refractory samples after a peak")
    deadband_scale: float = Field(default=0.5, ge=0.0, lt=1.0, description="return band, x T1/T2")
    init_samples: int = Field(default=200, ge=1, description="samples for the DC offset")
    baseline_samples: int = Field(
        default=2000, ge=1, description="N: no-contact samples for T1, T2"
    )
    min_threshold_v: float = Field(default=0.02, gt=0.0)
    floor_scale: float = Field(default=1e-3, ge=0.0)
    press_polarity: int = Field(default=1, description="sign of the press transient, 1 or -1")
    max_contact_s: float = Field(
        default=60.0, ge=0.0, description="0: never drop a latched contact"
    )
    sample_rate_hz: int = SAMPLE_RATE_HZ

    @property
    def max_contact_samples(self) -> int:
        return round(self.max_contact_s * self.sample_rate_hz)


@dataclass
class Calibration:
    """What the baseline step found, per channel."""

    offset: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    noise_v: np.ndarray  # std of the filtered baseline
    peak_v: np.ndarray  # max |filtered baseline|


def calibrate(settings: DetectorSettings, init: np.ndarray, baseline_y: np.ndarray) -> Calibration:
    """Offset and thresholds from the two buffers (shared by both implementations)."""
    s = settings
    offset = init.mean(axis=0)
    hi = np.abs(baseline_y.max(axis=0))
    lo = np.abs(baseline_y.min(axis=0))
    return Calibration(
        offset=offset,
        t1=np.maximum(s.alpha_th * hi, s.min_threshold_v),
        t2=-np.maximum(s.alpha_th * lo, s.min_threshold_v),
        noise_v=baseline_y.std(axis=0),
        peak_v=np.maximum(hi, lo),
    )


@dataclass(frozen=True)
class _Limits:
    """Per-channel comparison values, as (channels, 1) columns, computed once per calibration."""

    t1: np.ndarray
    t2: np.ndarray
    db_hi: np.ndarray
    db_lo: np.ndarray
    floor: np.ndarray  # (channels,)

    @classmethod
    def of(cls, s: DetectorSettings, cal: Calibration) -> _Limits:
        t1, t2 = cal.t1[:, None], cal.t2[:, None]
        return cls(
            t1,
            t2,
            s.deadband_scale * t1,
            s.deadband_scale * t2,
            s.floor_scale * np.minimum(cal.t1, -cal.t2),
        )


@dataclass
class BlockResult:
    contacts: np.ndarray  # (n, channels) bool, state after each sample
    events: np.ndarray  # EVENT_DTYPE, contact changes in sample order

    @property
    def n(self) -> int:
        return len(self.contacts)


@dataclass
class _State:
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


class ContactDetector:
    """Streaming detector: feed blocks of volts (n, channels), get contacts back."""

    def __init__(
        self, settings: DetectorSettings | None = None, channels: int = N_CHANNELS
    ) -> None:
        self.settings = settings or DetectorSettings()
        self.channels = channels
        self.reset()

    def reset(self) -> None:
        """Start over: offset, baseline ("hands off"), then detection."""
        self.calibration: Calibration | None = None
        self.sample = 0  # samples seen since the start
        self._init: list[np.ndarray] = []
        self._base: list[np.ndarray] = []
        self._st = _State(self.channels)

    @property
    def phase(self) -> str:
        s = self.settings
        if self.calibration is not None:
            return "detect"
        return "offset" if self.sample < s.init_samples else "baseline"

    @property
    def calibration_progress(self) -> float:
        s = self.settings
        return min(1.0, self.sample / (s.init_samples + s.baseline_samples))

    @property
    def contact(self) -> np.ndarray:
        return self._st.contact.copy()

    def process(self, volts: np.ndarray) -> BlockResult:
        volts = np.asarray(volts, dtype=np.float64)
        n = len(volts)
        if self.calibration is not None and n:
            return self._detect(volts)
        contacts = np.zeros((n, self.channels), bool)
        events: list[np.ndarray] = []
        k = 0
        while k < n:
            k += self._calibrating(volts[k:]) if self.calibration is None else 0
            if self.calibration is not None and k < n:
                res = self._detect(volts[k:])
                contacts[k:] = res.contacts
                events.append(res.events)
                k = n
        ev = np.concatenate(events) if events else np.empty(0, EVENT_DTYPE)
        return BlockResult(contacts, ev)

    def _calibrating(self, volts: np.ndarray) -> int:
        """Take what the calibration still needs; return how many samples were used."""
        s = self.settings
        used = 0
        need_init = s.init_samples - sum(len(b) for b in self._init)
        if need_init > 0:
            part = volts[:need_init]
            self._init.append(part)
            used = len(part)
            self.sample += used
            if used < need_init:
                return used
            self._offset = np.concatenate(self._init).mean(axis=0)
        need_base = s.baseline_samples - sum(len(b) for b in self._base)
        part = volts[used : used + need_base]
        if len(part):
            y, self._st.y = self._ema(part - self._offset, self._st.y)
            self._base.append(y)
            used += len(part)
            self.sample += len(part)
        if len(part) == need_base:
            self.calibration = calibrate(s, np.concatenate(self._init), np.concatenate(self._base))
            self._limits = _Limits.of(s, self.calibration)
            self._init, self._base = [], []
        return used

    def _ema(self, x: np.ndarray, y_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = self.settings.alpha
        y = lfilter([a], [1.0, -(1.0 - a)], x, axis=0, zi=((1.0 - a) * y_prev)[None, :])[0]
        return y, y[-1].copy()

    def _detect(self, volts: np.ndarray) -> BlockResult:
        s, cal, st = self.settings, self.calibration, self._st
        assert cal is not None
        n, start = len(volts), self.sample
        a = s.alpha
        # channels x samples: every per-channel scan below runs over contiguous memory
        x = np.ascontiguousarray((volts - cal.offset).T)
        y = lfilter([a], [1.0, -(1.0 - a)], x, axis=1, zi=((1.0 - a) * st.y)[:, None])[0]
        st.y = y[:, -1].copy()
        lim = self._limits
        enter = (y > lim.t1) | (y < lim.t2)
        peaks: list[tuple[int, int, bool]] = []  # (index in block, channel, contact)
        if st.active.any() or enter.any():
            leave = (y >= lim.db_lo) & (y <= lim.db_hi)
            active = _schmitt(enter, leave, st.active)
            busy = active.any(axis=1)
        else:  # the common block: nothing is or becomes active
            active, busy = None, np.zeros(self.channels, bool)
        quiet = ~busy & ((st.x_int != 0.0) | st.armed)
        idle = ~busy & ~quiet
        st.skip[idle] = np.maximum(st.skip[idle] - n, 0)
        if quiet.any():
            self._steady_run(np.flatnonzero(quiet), 0, n, lim.floor, peaks)
        if active is not None:
            if busy.any():
                # channels active for the whole block share one vectorised pass
                through = busy & active.all(axis=1)
                if through.any():
                    chans = np.flatnonzero(through)
                    self._active_through(chans, y[chans], peaks)
                for ch in np.flatnonzero(busy & ~through).tolist():
                    self._channel_runs(ch, y[ch], active[ch], lim.floor, peaks)
            st.active = active[:, -1].copy()

        changes = self._latch(peaks, start, n)
        self.sample += n
        return _result(changes, st.contact, n, start, self.channels)

    def _steady_run(
        self,
        chans: np.ndarray,
        k0: int,
        k1: int,
        floor: np.ndarray,
        peaks: list[tuple[int, int, bool]],
    ) -> None:
        """Samples k0..k1 steady for every channel in ``chans``: decay, maybe one peak each."""
        s, st = self.settings, self._st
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

    def _active_through(
        self, chans: np.ndarray, y: np.ndarray, peaks: list[tuple[int, int, bool]]
    ) -> None:
        """Channels active on every sample of the block: integrate, maybe one peak each."""
        s, st = self.settings, self._st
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
            peaks.append(
                (int(first[j]), int(chans[j]), bool(s.press_polarity * xs[j, first[j]] > 0))
            )
        st.m[chans] = np.where(armed & ~hit, np.maximum(m0, mag.max(axis=1)), m0)
        st.x_int[chans] = xs[:, -1]
        st.skip[chans] = np.where(
            hit, np.maximum(s.skip_samples - (n - 1 - first), 0), np.maximum(skip0 - n, 0)
        )
        st.armed[chans] = armed & ~hit

    def _steady_one(
        self, ch: int, k0: int, k1: int, floor: float, peaks: list[tuple[int, int, bool]]
    ) -> None:
        """``_steady_run`` for one channel, with scalar bookkeeping (the common case)."""
        s, st = self.settings, self._st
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
            flush_at = unarmed_from + int(
                np.searchsorted(-mag[unarmed_from:], -floor, side="right")
            )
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

    def _channel_runs(
        self,
        ch: int,
        y: np.ndarray,
        active: np.ndarray,
        floor: np.ndarray,
        peaks: list[tuple[int, int, bool]],
    ) -> None:
        s, st = self.settings, self._st
        bounds = np.flatnonzero(active[1:] != active[:-1]) + 1
        starts = [0, *bounds.tolist()]
        ends = [*bounds.tolist(), len(y)]
        for k0, k1 in zip(starts, ends, strict=True):
            if not active[k0]:
                if st.x_int[ch] != 0.0 or st.armed[ch]:
                    self._steady_one(ch, k0, k1, float(floor[ch]), peaks)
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

    def _latch(
        self, peaks: list[tuple[int, int, bool]], start: int, n: int
    ) -> list[tuple[int, int, bool]]:
        """Apply peaks and the max-contact release in order; return the changes."""
        st = self._st
        limit = self.settings.max_contact_samples
        changes: list[tuple[int, int, bool]] = []
        by_channel: dict[int, list[tuple[int, bool]]] = {}
        for k, ch, value in peaks:
            by_channel.setdefault(ch, []).append((k, value))
        for ch, items in by_channel.items():
            for k, value in sorted(items):
                self._expire(ch, start, start + k, changes)
                if value:
                    st.since[ch] = start + k
                if st.contact[ch] != value:
                    st.contact[ch] = value
                    changes.append((k, ch, value))
        if limit:
            for ch in np.flatnonzero(st.contact & (st.since + limit < start + n)).tolist():
                self._expire(ch, start, start + n, changes)
        changes.sort()
        return changes

    def _expire(self, ch: int, start: int, upto: int, changes: list[tuple[int, int, bool]]) -> None:
        """Drop a contact held ``max_contact_s`` at a sample before ``upto``."""
        limit = self.settings.max_contact_samples
        st = self._st
        if limit and st.contact[ch] and st.since[ch] + limit < upto:
            st.contact[ch] = False
            changes.append((int(st.since[ch] + limit - start), ch, False))


def _schmitt(enter: np.ndarray, leave: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """(channels, n): active[:, k] = enter[:, k] or (active[:, k-1] and not leave[:, k])."""
    n = enter.shape[1]
    if not prev.any() and not enter.any():
        return np.zeros_like(enter)
    events = enter | leave
    if not events.any():
        return np.repeat(prev[:, None], n, axis=1)
    idx = np.where(events, np.arange(n, dtype=np.int32)[None, :], -1)
    last = np.maximum.accumulate(idx, axis=1)
    latched = np.take_along_axis(enter, np.maximum(last, 0), axis=1)
    return np.where(last >= 0, latched, prev[:, None])


def _result(
    changes: list[tuple[int, int, bool]], final: np.ndarray, n: int, start: int, channels: int
) -> BlockResult:
    """Per-sample contact states from the state at the end and the changes."""
    if not changes:
        return BlockResult(np.repeat(final[None, :], n, axis=0), np.empty(0, EVENT_DTYPE))
    contacts = np.empty((n, channels), bool)
    state = final.copy()
    for _k, ch, value in reversed(changes):
        state[ch] = not value
    contacts[:] = state
    for k, ch, value in changes:
        contacts[k:, ch] = value
    events = np.array([(start + k, ch + 1, v) for k, ch, v in changes], dtype=EVENT_DTYPE)
    return BlockResult(contacts, events)
