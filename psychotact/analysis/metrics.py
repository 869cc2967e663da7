"""Classification metrics for psychophysics, pure numpy on confusion counts.

Every function takes counts ``cm[..., presented, answered]`` (a stack of matrices works
too) so per-subject values for a thousand subjects are one call, not a loop.
Undefined values (no trials, a class never presented) are NaN, never 0.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def confusion_counts(
    group: np.ndarray, stim: np.ndarray, resp: np.ndarray, n_groups: int, k: int
) -> np.ndarray:
    """(n_groups, k, k) counts; rows = presented class, columns = answered class."""
    flat = (np.asarray(group, np.int64) * k + stim) * k + resp
    return np.bincount(flat, minlength=n_groups * k * k).reshape(n_groups, k, k)


def _trials(cm: np.ndarray) -> np.ndarray:
    return cm.sum(axis=(-2, -1))


def accuracy(cm: np.ndarray) -> np.ndarray:
    n = _trials(cm)
    hits = np.trace(cm, axis1=-2, axis2=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, hits / np.where(n > 0, n, 1), np.nan)


def recalls(cm: np.ndarray) -> np.ndarray:
    """Per-class recall (hits / presentations); NaN for a class never presented."""
    presented = cm.sum(axis=-1)
    hits = np.diagonal(cm, axis1=-2, axis2=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(presented > 0, hits / np.where(presented > 0, presented, 1), np.nan)


def balanced_accuracy(cm: np.ndarray) -> np.ndarray:
    """Mean recall over the classes that were presented."""
    r = recalls(cm)
    present = ~np.isnan(r)
    count = present.sum(axis=-1)
    total = np.where(present, r, 0.0).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.where(count > 0, count, 1), np.nan)


def cohen_kappa(cm: np.ndarray) -> np.ndarray:
    """Agreement between presented and answered beyond what the marginals give by chance.
    NaN when chance agreement is 1 (one class only on both sides) or there are no trials."""
    cm = np.asarray(cm, dtype=float)
    n = _trials(cm)
    safe_n = np.where(n > 0, n, 1)
    po = np.trace(cm, axis1=-2, axis2=-1) / safe_n
    pe = (cm.sum(axis=-1) * cm.sum(axis=-2)).sum(axis=-1) / safe_n**2
    with np.errstate(invalid="ignore", divide="ignore"):
        kappa = (po - pe) / (1 - pe)
    return np.where((n > 0) & (pe < 1), kappa, np.nan)


def wilson_interval(
    hits: np.ndarray, n: np.ndarray, confidence: float = 0.95
) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval for a proportion; NaN where n == 0."""
    hits = np.asarray(hits, dtype=float)
    n = np.asarray(n, dtype=float)
    z = stats.norm.ppf(0.5 + confidence / 2)
    safe = np.where(n > 0, n, 1)
    p = hits / safe
    centre = (p + z * z / (2 * safe)) / (1 + z * z / safe)
    half = z / (1 + z * z / safe) * np.sqrt(p * (1 - p) / safe + z * z / (4 * safe * safe))
    # Exact ends: 0 hits gives low 0 and all hits high 1 (rounding would leave 1e-17 off).
    low = np.where(hits == 0, 0.0, np.clip(centre - half, 0, 1))
    high = np.where(hits == n, 1.0, np.clip(centre + half, 0, 1))
    low = np.where(n > 0, low, np.nan)
    high = np.where(n > 0, high, np.nan)
    return low, high


def binomial_p_above_chance(hits: np.ndarray, n: np.ndarray, chance: float) -> np.ndarray:
    """Exact one-sided binomial test, P(X >= hits) for X ~ Bin(n, chance)."""
    hits = np.asarray(hits)
    n = np.asarray(n)
    p = stats.binom.sf(hits - 1, n, chance)
    return np.where(n > 0, p, np.nan)


def near_miss(cm: np.ndarray, neighbours: np.ndarray) -> tuple[float, float, int]:
    """(share of errors to a neighbouring class, the share expected if errors went to any
    wrong class alike, number of errors). Shares are NaN without errors."""
    cm = np.asarray(cm)
    k = cm.shape[-1]
    off = ~np.eye(k, dtype=bool)
    errors = int(cm[off].sum())
    if errors == 0:
        return math.nan, math.nan, 0
    share = float(cm[neighbours & off].sum()) / errors
    row_errors = (cm * off).sum(axis=1)
    expected_row = neighbours.sum(axis=1) / (k - 1)
    expected = float((row_errors * expected_row).sum()) / errors
    return share, expected, errors


def mutual_information_bits(cm: np.ndarray) -> float:
    """Plug-in information transfer (bits per trial) of a confusion count matrix."""
    cm = np.asarray(cm, dtype=float)
    n = cm.sum()
    if n == 0:
        return math.nan
    joint = cm / n
    ps = joint.sum(axis=1, keepdims=True)
    pr = joint.sum(axis=0, keepdims=True)
    nz = joint > 0
    return float((joint[nz] * np.log2(joint[nz] / (ps @ pr)[nz])).sum())


def information_bias_bits(cm: np.ndarray) -> float:
    """First-order upward bias of the plug-in estimate when there is no information
    (Miller 1955; Treves & Panzeri 1995): (R_s - 1)(R_r - 1) / (2 N ln 2) bits, with R_s
    classes presented, R_r classes answered and N trials. It is also the mean of the
    shuffled-answer null for large N, so it can be checked against the permutation null.
    """
    cm = np.asarray(cm)
    n = cm.sum()
    if n == 0:
        return math.nan
    r_s = int((cm.sum(axis=1) > 0).sum())
    r_r = int((cm.sum(axis=0) > 0).sum())
    return (r_s - 1) * (r_r - 1) / (2 * n * math.log(2))


def permutation_null_bits(
    cm: np.ndarray, n_permutations: int, rng: np.random.Generator
) -> np.ndarray:
    """Information transfer after shuffling answers against presentations: what the
    plug-in estimate gives with this many trials and these marginals but no information.

    A shuffle only matters through the table it makes, and that table has the
    multivariate hypergeometric law row by row, so tables are drawn directly: cost per
    shuffle grows with the number of classes, not of trials.
    """
    cm = np.asarray(cm, dtype=np.int64)
    rows = cm.sum(axis=1)
    cols = cm.sum(axis=0)
    out = np.empty(n_permutations)
    table = np.empty_like(cm)
    for p in range(n_permutations):
        remaining = cols.copy()
        for i, n_i in enumerate(rows):
            table[i] = rng.multivariate_hypergeometric(remaining, int(n_i))
            remaining -= table[i]
        out[p] = mutual_information_bits(table)
    return out


def sample_sd(values: np.ndarray) -> float:
    """SD across subjects with ddof = 1; NaN (undefined) with fewer than two values."""
    values = np.asarray(values, dtype=float)
    values = values[~np.isnan(values)]
    return float(values.std(ddof=1)) if values.size >= 2 else math.nan
