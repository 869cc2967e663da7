"""The detector's EMA, ``y = a*x + (1-a)*y``, along the rows of a (channels, n) block.

``scipy.signal.lfilter`` runs it with the same two roundings per sample as the
scalar formula. Its argument checks cost about as much as filtering a 10 ms
block of 64 channels, so the block path calls the kernel behind it directly,
but only when that kernel is there and gives exactly what ``lfilter`` gives on
a probe; otherwise ``lfilter`` itself (same numbers, a little slower).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.signal import lfilter

Filter = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def checked_lfilter(b: np.ndarray, a: np.ndarray, x: np.ndarray, zi: np.ndarray):
    """``lfilter`` along axis 1: (y, final conditions)."""
    return lfilter(b, a, x, axis=1, zi=zi)


def _direct() -> Filter | None:
    try:
        from scipy.signal._sigtools import _linear_filter
    except ImportError:
        return None

    def direct(b: np.ndarray, a: np.ndarray, x: np.ndarray, zi: np.ndarray):
        return _linear_filter(b, a, x, 1, zi)

    rng = np.random.default_rng(0)
    x, zi = rng.normal(size=(3, 64)), rng.normal(size=(3, 1))
    b, a = np.array([0.09]), np.array([1.0, -0.91])
    try:
        got, want = direct(b, a, x, zi), checked_lfilter(b, a, x, zi)
        same = all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
    except Exception:  # any change in scipy's private kernel: use lfilter
        return None
    return direct if same else None


ema_rows: Filter = _direct() or checked_lfilter
