"""The method of limits for one pad: hand-worked examples and properties."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.calibration.limits import (
    Direction,
    LimitsSettings,
    PadLimits,
    PadStatus,
    Response,
    replay,
)
from psychotact.calibration.presets import PRESETS

F, N, D = Response.FELT, Response.NOT_FELT, Response.DISCOMFORT
CLASSIC = PRESETS["classic"]


def drive(limits: PadLimits, threshold: float) -> list[float]:
    """Answer like an ideal observer; return the amplitudes presented."""
    shown = []
    while (p := limits.next_presentation()) is not None:
        shown.append(p.amplitude_ma)
        limits.record(F if p.amplitude_ma >= threshold else N)
    return shown


def test_classic_series_by_hand() -> None:
    limits = PadLimits(1, CLASSIC, cap_ma=6.0)
    shown = drive(limits, threshold=1.05)
    # ascending from 0.5 in 0.2 steps: no at 0.9, yes at 1.1 -> 1.0
    # descending from 1.0 + 1.0 = 2.0: yes down to 1.2, no at 1.0 -> 1.1
    # ascending again -> 1.0; descending from mean(1.0, 1.1, 1.0) + 1 = 2.0 -> 1.1
    assert shown == [
        0.5,
        0.7,
        0.9,
        1.1,
        2.0,
        1.8,
        1.6,
        1.4,
        1.2,
        1.0,
        0.5,
        0.7,
        0.9,
        1.1,
        2.0,
        1.8,
        1.6,
        1.4,
        1.2,
        1.0,
    ]
    r = limits.result()
    assert r.status == PadStatus.MEASURED
    assert r.transitions_ma == (1.0, 1.1, 1.0, 1.1)
    assert r.threshold_ma == pytest.approx(1.05)
    assert r.spread_ma == pytest.approx(0.058, abs=1e-3)
    assert [t.presentation.direction for t in r.trials][:5] == [Direction.ASCENDING] * 4 + [
        Direction.DESCENDING
    ]
    assert len(r.trials) == 20


def test_transition_is_the_midpoint_of_the_last_no_and_first_yes() -> None:
    s = LimitsSettings(series=1, step_ma=0.2, ascending_start_ma=1.0)
    limits = replay(5, s, 6.0, [N, N, F])
    assert [t.presentation.amplitude_ma for t in limits.trials] == [1.0, 1.2, 1.4]
    assert limits.result().transitions_ma == (1.3,)
    assert limits.done


def test_descending_series_with_a_start_below_threshold_walks_up() -> None:
    s = LimitsSettings(series=2, step_ma=0.2, ascending_start_ma=0.5, descending_offset_ma=0.2)
    # ascending: n 0.5, f 0.7 -> 0.6; descending from 0.8: n (a lapse), then f at 1.0 -> 0.9
    limits = replay(2, s, 6.0, [N, F, N, F])
    assert [t.presentation.amplitude_ma for t in limits.trials] == [0.5, 0.7, 0.8, 1.0]
    assert limits.result().transitions_ma == (0.6, 0.9)
    assert limits.result().threshold_ma == pytest.approx(0.75)


def test_ascending_start_already_felt_steps_down_below_it() -> None:
    s = LimitsSettings(series=1, ascending_start_ma=1.0)
    limits = replay(3, s, 6.0, [F, F, N])
    assert [t.presentation.amplitude_ma for t in limits.trials] == [1.0, 0.8, 0.6]
    assert limits.result().transitions_ma == (0.7,)


def test_not_felt_at_the_cap_is_reported_not_invented() -> None:
    limits = PadLimits(4, CLASSIC, cap_ma=1.5)
    shown = drive(limits, threshold=3.0)
    assert shown == [0.5, 0.7, 0.9, 1.1, 1.3, 1.5]  # clamped to the cap, then stop
    r = limits.result()
    assert r.status == PadStatus.NOT_FELT_AT_CAP
    assert r.threshold_ma is None and r.spread_ma is None


def test_descending_start_above_the_cap_is_clamped() -> None:
    limits = replay(6, CLASSIC, 1.6, [N, N, N, F])  # transition 1.0; descending would start at 2.0
    assert limits.next_presentation().amplitude_ma == 1.6  # type: ignore[union-attr]


def test_the_cap_below_a_discomfort_is_one_step_below() -> None:
    limits = replay(7, LimitsSettings(series=1, ascending_start_ma=1.5), 6.0, [N])
    assert limits.next_presentation().amplitude_ma == 1.7  # type: ignore[union-attr]
    limits.record(D)  # 1.7 - 0.1 is 1.5999... in floats: still a 1.6 mA cap
    assert limits.cap_ma == 1.6


def test_discomfort_lowers_the_cap_below_it_and_counts_as_felt() -> None:
    s = LimitsSettings(series=2, ascending_start_ma=0.5, descending_offset_ma=3.0)
    limits = replay(7, s, 6.0, [N, F])  # transition 0.6; descending from 3.6
    assert limits.next_presentation().amplitude_ma == 3.6  # type: ignore[union-attr]
    limits.record(D)
    assert limits.discomfort_ma == 3.6
    assert limits.cap_ma == 3.5
    assert limits.next_presentation().amplitude_ma == 3.4  # type: ignore[union-attr]
    r = limits.result()
    assert r.discomfort_ma == 3.6 and r.cap_ma == 3.5


def test_fast_preset_starts_near_its_seed() -> None:
    limits = PadLimits(9, PRESETS["fast"], 6.0, seed_ma=2.0)
    shown = drive(limits, threshold=2.05)
    assert shown[0] == pytest.approx(2.0 - PRESETS["fast"].seed_margin_ma)
    assert len(shown) <= 6
    assert limits.result().threshold_ma == pytest.approx(2.05, abs=0.15)


def test_fast_preset_without_a_seed_walks_coarse_first() -> None:
    limits = PadLimits(9, PRESETS["fast"], 6.0)
    shown = drive(limits, threshold=2.05)
    assert shown[:4] == [0.5, 1.1, 1.7, 2.3]  # the coarse walk: not a series
    r = limits.result()
    assert len(r.transitions_ma) == 2
    assert r.threshold_ma == pytest.approx(2.05, abs=0.15)


def test_a_false_alarm_on_the_first_coarse_pulse_is_not_a_pad_not_felt() -> None:
    limits = replay(9, PRESETS["fast"], 6.0, [F, N])  # felt at 0.5 (false alarm), not at 0.1
    assert not limits.done
    shown = drive(limits, threshold=2.0)
    r = limits.result()
    assert r.status == PadStatus.MEASURED and abs(r.threshold_ma - 2.0) <= 0.3  # type: ignore[operator]
    assert max(shown) <= 2.6  # rose in coarse steps once far above the start, not beyond


def test_recording_after_the_end_is_refused() -> None:
    limits = replay(1, LimitsSettings(series=1), 6.0, [N, F])
    with pytest.raises(ValueError, match="done"):
        limits.record(F)


responses = st.lists(st.sampled_from([F, N, D]), max_size=80)
caps = st.floats(min_value=0.0, max_value=10.0, allow_nan=False)
seeds = st.none() | st.floats(min_value=-2.0, max_value=12.0, allow_nan=False)


@given(answers=responses, cap=caps, seed=seeds, preset=st.sampled_from(sorted(PRESETS)))
@settings(max_examples=300, deadline=None)
def test_no_presentation_above_the_cap_ever(answers, cap, seed, preset) -> None:
    limits = PadLimits(1, PRESETS[preset], cap, seed)
    cap_now = limits.cap_ma
    assert cap_now <= cap + 1e-6
    for answer in answers:
        p = limits.next_presentation()
        if p is None:
            break
        assert 0.0 < p.amplitude_ma <= cap + 1e-6
        assert p.amplitude_ma <= cap_now
        limits.record(answer)
        if answer == D:
            assert limits.cap_ma < p.amplitude_ma  # lowered below the discomfort
        assert limits.cap_ma <= cap_now  # a cap never rises
        cap_now = limits.cap_ma
    r = limits.result()
    if r.status == PadStatus.NOT_FELT_AT_CAP:
        assert r.threshold_ma is None


@given(answers=responses, cap=caps, seed=seeds)
@settings(max_examples=200, deadline=None)
def test_the_state_is_a_function_of_the_responses(answers, cap, seed) -> None:
    a = PadLimits(1, PRESETS["fast"], cap, seed)
    for answer in answers:
        if a.done:
            break
        a.record(answer)
    b = replay(1, PRESETS["fast"], cap, [t.response for t in a.trials], seed)
    assert a.result() == b.result()
    assert a.next_presentation() == b.next_presentation()


@given(
    threshold=st.floats(min_value=0.3, max_value=5.5), cap=st.floats(min_value=0.5, max_value=10)
)
@settings(max_examples=200, deadline=None)
def test_an_ideal_observer_is_measured_within_a_step(threshold, cap) -> None:
    limits = PadLimits(1, CLASSIC, cap)
    drive(limits, threshold)
    r = limits.result()
    if threshold <= limits.cap_ma:
        assert r.status == PadStatus.MEASURED
        assert abs(r.threshold_ma - threshold) <= CLASSIC.step_ma  # type: ignore[operator]
    else:
        assert r.status == PadStatus.NOT_FELT_AT_CAP
