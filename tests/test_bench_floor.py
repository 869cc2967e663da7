"""The link bench's floor: the wire's least time per update, from the workload alone."""

from __future__ import annotations

import math
import random

import pytest

from psychotact.bench._floor import first_at_or_after, floors, utilisation
from psychotact.bench._link_attainable import encode_all
from psychotact.bench._workloads import fd_touches
from psychotact.bench.link import turnaround_s
from psychotact.stim.profile_files import load_profile


def test_an_update_waits_only_for_what_is_left_of_the_previous_ones_own_commands() -> None:
    times = [0.0, 0.002, 1.0, 1.0005]
    alone = [0.010, 0.004, 0.003, 0.003]
    assert floors(times, alone) == pytest.approx([0.010, 0.008 + 0.004, 0.003, 0.0025 + 0.003])


def test_utilisation_says_when_the_wire_cannot_carry_every_change_alone() -> None:
    assert utilisation([0.0, 1.0], [0.25, 0.25]) == pytest.approx(0.5)
    assert utilisation([0.0, 0.01], [0.02, 0.02]) > 1
    assert math.isinf(utilisation([0.0], [0.1]))


def test_first_record_at_or_after_a_seq() -> None:
    assert first_at_or_after([1, 3, 7], [0.1, 0.3, 0.7], 2) == 0.3
    assert first_at_or_after([1, 3, 7], [0.1, 0.3, 0.7], 7) == 0.7
    assert math.isinf(first_at_or_after([1, 3, 7], [0.1, 0.3, 0.7], 8))


def test_each_update_costs_its_commands_bytes_at_the_baud_plus_a_turnaround_each() -> None:
    profile = load_profile("tactility64")
    events = fd_touches(random.Random(1), touches=2)
    done = encode_all(events, "driver", profile)
    per_update, alone = done.bytes_per_update, done.alone_s
    assert len(alone) == len(events)
    turn = turnaround_s(profile)
    assert 0 < turn < 0.002  # ~0.5 ms processing + "Re:[] ok" at 115200 baud
    # The first change pays stim on too; every change at least one command and its reply.
    assert all(a >= profile.link.wire_seconds(20) + turn for a in alone)
    total_bytes = per_update * len(events)
    commands_time = sum(alone)
    assert commands_time >= profile.link.wire_seconds(round(total_bytes))


def test_the_command_on_the_wire_is_the_last_one_written_by_then() -> None:
    from psychotact.bench._floor import command_on_wire

    wire = [(0.0, 0.01), (0.02, 0.05)]
    ends = [e for _, e in wire]
    assert command_on_wire(ends, wire, 0.0101) == (0.0, 0.01)
    assert command_on_wire(ends, wire, 0.05) == (0.02, 0.05)
    assert command_on_wire(ends, wire, 0.005) == (0.005, 0.005)  # nothing written yet


def test_to_the_wire_is_the_wire_records_last_byte_not_when_the_driver_saw_it() -> None:
    from psychotact.bench.link import summarise

    # One change at 0; its command on the wire 1-11 ms; the writer's write returned 2 ms
    # later (a thread waking): to the wire is 11 ms, seen written 13 ms.
    run = {
        "changes": [(1, 0.0)],
        "written": [(1, 0.013)],
        "acked": [(1, 0.015)],
        "wire": [(0.001, 0.011)],
        "sent": 100,
        "violations": 0,
        "final_ok": True,
    }
    got = summarise(run, [0.0], [0.012], 0.001)
    assert got["p99_ms"] == pytest.approx(11.0)
    assert got["seen_written_p99_ms"] == pytest.approx(13.0)
    assert got["before_first_byte_p99_ms"] == pytest.approx(1.0)
    assert got["after_last_byte_p99_ms"] == pytest.approx(2.0)
    assert got["overhead_p99_ms"] == pytest.approx(1.0)
