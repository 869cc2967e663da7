"""Properties of the metrics over random confusion matrices (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from psychotact.analysis import metrics

matrices = st.integers(2, 6).flatmap(
    lambda k: arrays(np.int64, (k, k), elements=st.integers(0, 12))
)


@settings(max_examples=150, deadline=None)
@given(matrices)
def test_scores_are_bounded_and_consistent(cm: np.ndarray) -> None:
    n = cm.sum()
    acc = metrics.accuracy(cm)
    if n == 0:
        assert np.isnan(acc)
        return
    assert 0 <= acc <= 1
    bal = metrics.balanced_accuracy(cm)
    assert 0 <= bal <= 1
    kappa = metrics.cohen_kappa(cm)
    assert np.isnan(kappa) or -1 - 1e-9 <= kappa <= 1 + 1e-9
    low, high = metrics.wilson_interval(np.trace(cm), n)
    assert low <= acc <= high
    k = cm.shape[0]
    info = metrics.mutual_information_bits(cm)
    assert -1e-9 <= info <= np.log2(k) + 1e-9
    p = metrics.binomial_p_above_chance(np.trace(cm), n, 1 / k)
    assert 0 <= p <= 1


@settings(max_examples=100, deadline=None)
@given(matrices)
def test_near_miss_share_is_a_share_of_errors(cm: np.ndarray) -> None:
    k = cm.shape[0]
    near = np.zeros((k, k), dtype=bool)
    for i in range(k - 1):
        near[i, i + 1] = near[i + 1, i] = True
    share, expected, errors = metrics.near_miss(cm, near)
    assert errors == cm.sum() - np.trace(cm)
    if errors:
        assert 0 <= share <= 1 and 0 <= expected <= 1
        if k == 2:  # the only wrong class is the neighbour
            assert share == expected == 1


@settings(max_examples=100, deadline=None)
@given(matrices)
def test_stacked_equals_one_by_one(cm: np.ndarray) -> None:
    stack = np.stack([cm, cm.T, np.diag(np.diag(cm))])
    for fn in (metrics.accuracy, metrics.balanced_accuracy, metrics.cohen_kappa):
        together = fn(stack)
        alone = np.array([fn(m) for m in stack])
        np.testing.assert_allclose(together, alone, equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 2)), min_size=1, max_size=60
    )
)
def test_grouped_counts_sum_to_pooled(trials: list[tuple[int, int, int]]) -> None:
    stim, resp, group = (np.array(x) for x in zip(*trials, strict=True))
    grouped = metrics.confusion_counts(group, stim, resp, 3, 4)
    pooled = metrics.confusion_counts(np.zeros_like(group), stim, resp, 1, 4)[0]
    assert (grouped.sum(axis=0) == pooled).all()
    assert pooled.sum() == len(trials)
