"""Schedules: counts per class and phase, blocked randomisation, reproducibility."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.errors import InputError
from psychotact.files.protocols import all_protocols, protocol_for
from psychotact.model.protocol import PHASE_ORDER, PhaseId, TaskId
from psychotact.session.schedule import Schedule, make_schedule, parse_phases

PROTOCOLS = all_protocols()


@pytest.mark.parametrize("task", list(TaskId))
def test_every_class_reps_times_in_every_phase(task: TaskId) -> None:
    protocol = PROTOCOLS[task]
    schedule = make_schedule(protocol, seed=7)
    assert schedule.phase_ids == PHASE_ORDER
    for phase in schedule.phases:
        counts = Counter(phase.stimuli)
        assert counts == {c: 5 for c in protocol.class_ids}
        assert phase.n_trials == 5 * len(protocol.classes)


def test_familiarization_is_grouped_in_class_order() -> None:
    protocol = PROTOCOLS[TaskId.FD]
    fam = make_schedule(protocol, seed=1).phase(PhaseId.FAMILIARIZATION)
    assert fam.order == "grouped"
    assert list(fam.stimuli) == [c for c in protocol.class_ids for _ in range(5)]
    cycled = make_schedule(protocol, seed=1, familiarization_order="cycled")
    assert list(cycled.phase(PhaseId.FAMILIARIZATION).stimuli) == list(protocol.class_ids) * 5


@given(seed=st.integers(0, 2**31 - 1), task=st.sampled_from(list(TaskId)), reps=st.integers(1, 8))
@settings(max_examples=60, deadline=None)
def test_blocks_hold_every_class_once_and_no_immediate_repeats(
    seed: int, task: TaskId, reps: int
) -> None:
    protocol = PROTOCOLS[task]
    k = len(protocol.classes)
    schedule = make_schedule(protocol, seed=seed, repetitions=reps)
    for phase_id in (PhaseId.SUPERVISED, PhaseId.VALIDATION):
        stimuli = schedule.phase(phase_id).stimuli
        assert len(stimuli) == reps * k
        for b in range(reps):
            assert sorted(stimuli[b * k : (b + 1) * k]) == sorted(protocol.class_ids)
        assert all(a != b for a, b in itertools.pairwise(stimuli))
        assert [schedule.phase(phase_id).block_of(i) for i in (1, k, k + 1)] == [1, 1, 2]


def test_repeats_allowed_when_the_protocol_allows_them() -> None:
    protocol = PROTOCOLS[TaskId.PD]
    phases = tuple(p.model_copy(update={"no_immediate_repeats": False}) for p in protocol.phases)
    relaxed = protocol.model_copy(update={"phases": phases})
    found = False
    for seed in range(200):
        s = make_schedule(relaxed, seed=seed).phase(PhaseId.VALIDATION).stimuli
        found |= any(a == b for a, b in itertools.pairwise(s))
    assert found  # with 3 classes a block boundary repeat happens within 200 seeds


def test_seed_reproducibility_and_independence_from_phase_subset() -> None:
    protocol = PROTOCOLS[TaskId.SiD]
    a = make_schedule(protocol, seed=42)
    b = make_schedule(protocol, seed=42)
    assert a == b
    c = make_schedule(protocol, seed=43)
    assert a.phase(PhaseId.VALIDATION).stimuli != c.phase(PhaseId.VALIDATION).stimuli
    only_val = make_schedule(protocol, phases=[PhaseId.VALIDATION], seed=42)
    assert only_val.phase(PhaseId.VALIDATION) == a.phase(PhaseId.VALIDATION)
    # supervised and validation differ (their own generators)
    assert a.phase(PhaseId.SUPERVISED).stimuli != a.phase(PhaseId.VALIDATION).stimuli


def test_schedule_round_trips_through_data() -> None:
    s = make_schedule(protocol_for("HD"), phases=parse_phases("val,sup"), seed=5)
    assert s.phase_ids == (PhaseId.VALIDATION, PhaseId.SUPERVISED)
    assert Schedule.from_data(s.to_data()) == s
    assert s.seed == 5 and s.n_trials == 30


def test_unseeded_schedules_record_their_seed() -> None:
    s = make_schedule(protocol_for("FD"))
    assert make_schedule(protocol_for("FD"), seed=s.seed) == s


@pytest.mark.parametrize("bad", ["foo", "val,val", ""])
def test_bad_phase_names_are_refused(bad: str) -> None:
    with pytest.raises(InputError):
        parse_phases(bad)
