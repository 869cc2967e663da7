"""Metrics against small cases computed by hand (the arithmetic is in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from psychotact.analysis import metrics
from psychotact.analysis.neighbours import neighbour_matrix

# Presented class 0: 4 trials, 3 right, 1 answered as class 1; class 1: 2 right;
# class 2: 1 trial, answered as class 0. Class 2 is never answered.
CM = np.array([[3, 1, 0], [0, 2, 0], [1, 0, 0]])


def test_accuracy_recall_balanced_accuracy() -> None:
    assert metrics.accuracy(CM) == pytest.approx(5 / 7)
    assert metrics.recalls(CM) == pytest.approx([0.75, 1.0, 0.0])
    assert metrics.balanced_accuracy(CM) == pytest.approx(1.75 / 3)


def test_class_never_presented_is_left_out_of_balanced_accuracy() -> None:
    cm = np.array([[2, 0, 0], [1, 1, 0], [0, 0, 0]])
    assert np.isnan(metrics.recalls(cm)[2])
    assert metrics.balanced_accuracy(cm) == pytest.approx((1.0 + 0.5) / 2)


def test_kappa_by_hand() -> None:
    # po = 5/7; row margins 4 2 1, column margins 4 3 0: pe = (16 + 6 + 0) / 49
    # kappa = (35/49 - 22/49) / (1 - 22/49) = 13/27
    assert metrics.cohen_kappa(CM) == pytest.approx(13 / 27)
    assert metrics.cohen_kappa(np.diag([5, 5])) == pytest.approx(1.0)
    assert np.isnan(metrics.cohen_kappa(np.array([[3, 0], [0, 0]])))  # pe = 1
    assert np.isnan(metrics.cohen_kappa(np.zeros((2, 2))))


def test_stacked_matrices_give_one_value_each() -> None:
    stack = np.stack([CM, np.diag([1, 1, 1]), np.zeros((3, 3), int)])
    acc = metrics.accuracy(stack)
    assert acc[:2] == pytest.approx([5 / 7, 1.0])
    assert np.isnan(acc[2])


def test_wilson_interval_by_hand() -> None:
    # k = 5, n = 7, z = 1.959964: centre (p + z^2/2n)/(1 + z^2/n) = 0.988676/1.548780;
    # half-width z/(1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2) = 1.265489 * 0.220803
    low, high = metrics.wilson_interval(np.array(5), np.array(7))
    assert float(low) == pytest.approx(0.358934, abs=1e-5)
    assert float(high) == pytest.approx(0.917782, abs=1e-5)
    low, high = metrics.wilson_interval(np.array(0), np.array(0))
    assert np.isnan(low) and np.isnan(high)


def test_exact_binomial_against_chance_by_hand() -> None:
    # P(X >= 5), X ~ Bin(7, 1/3) = (21*4 + 7*2 + 1) / 3^7 = 99/2187
    p = metrics.binomial_p_above_chance(np.array(5), np.array(7), 1 / 3)
    assert float(p) == pytest.approx(99 / 2187)
    assert float(metrics.binomial_p_above_chance(np.array(0), np.array(4), 0.5)) == 1.0


def test_near_miss_ordinal() -> None:
    # errors 0->1 (neighbour) and 2->0 (two steps): share 1/2; by chance a wrong answer
    # from class 0 or 2 is a neighbour half the time: expected 1/2.
    share, expected, n = metrics.near_miss(CM, neighbour_matrix("PD"))
    assert (share, expected, n) == (0.5, 0.5, 2)


def test_near_miss_fd_uses_hand_neighbours() -> None:
    near = neighbour_matrix("FD")
    ids = ["thumb", "index", "middle", "ring", "little", "palm"]
    assert near[ids.index("index"), ids.index("middle")]
    assert not near[ids.index("index"), ids.index("ring")]
    assert near[ids.index("palm")].sum() == 5  # the palm is next to every digit
    cm = np.zeros((6, 6), int)
    np.fill_diagonal(cm, 4)
    cm[1, 2] = 2  # index -> middle: near
    cm[4, 0] = 1  # little -> thumb: far
    share, expected, n = metrics.near_miss(cm, near)
    # expected: index row has 3 neighbours of 5 wrong classes, little row 2 of 5
    assert (share, n) == (pytest.approx(2 / 3), 3)
    assert expected == pytest.approx((2 * 3 / 5 + 1 * 2 / 5) / 3)


def test_no_errors_no_near_miss_share() -> None:
    share, expected, n = metrics.near_miss(np.diag([3, 3]), neighbour_matrix("HD")[:2, :2])
    assert math.isnan(share) and math.isnan(expected) and n == 0


def test_information_transfer_by_hand() -> None:
    assert metrics.mutual_information_bits(np.diag([5, 5])) == pytest.approx(1.0)
    assert metrics.mutual_information_bits(np.ones((2, 2))) == pytest.approx(0.0)
    # joint .5 0 / .25 .25; p(s) .5 .5; p(r) .75 .25:
    # .5 log2(.5/.375) + .25 log2(.25/.375) + .25 log2(.25/.125) = 0.311278
    assert metrics.mutual_information_bits(np.array([[2, 0], [1, 1]])) == pytest.approx(
        0.311278, abs=1e-6
    )
    # bias (2-1)(2-1) / (2 * 10 * ln 2)
    assert metrics.information_bias_bits(np.diag([5, 5])) == pytest.approx(1 / (20 * math.log(2)))


def test_permutation_null_is_near_the_bias_and_below_real_information() -> None:
    rng = np.random.default_rng(1)
    cm = np.diag([50] * 4)
    null = metrics.permutation_null_bits(cm, 300, rng)
    assert null.mean() == pytest.approx(metrics.information_bias_bits(cm), rel=0.3)
    assert null.max() < 0.5 < metrics.mutual_information_bits(cm)


def test_drawn_tables_match_shuffling_trials() -> None:
    """The hypergeometric shortcut gives the same null as shuffling the answers."""
    cm = np.array([[6, 2, 0], [1, 5, 3], [0, 2, 7]])
    stim = np.repeat(np.arange(3), cm.sum(axis=1))
    resp = np.concatenate([np.repeat(np.arange(3), row) for row in cm])
    rng = np.random.default_rng(2)
    shuffled = [
        metrics.mutual_information_bits(
            np.bincount(stim * 3 + rng.permutation(resp), minlength=9).reshape(3, 3)
        )
        for _ in range(3000)
    ]
    drawn = metrics.permutation_null_bits(cm, 3000, np.random.default_rng(3))
    assert drawn.mean() == pytest.approx(np.mean(shuffled), rel=0.05)
    assert np.quantile(drawn, 0.95) == pytest.approx(np.quantile(shuffled, 0.95), rel=0.08)


def test_sd_needs_two_subjects() -> None:
    assert metrics.sample_sd(np.array([0.6, 0.8])) == pytest.approx(math.sqrt(0.02))
    assert math.isnan(metrics.sample_sd(np.array([0.9])))
