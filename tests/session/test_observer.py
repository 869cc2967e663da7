"""The simulated subject: answers from what was delivered, errs towards neighbours and with missing pads."""

from __future__ import annotations

import random
from collections import Counter

from psychotact.files.protocols import protocol_for
from psychotact.model.default_mapping import default_mapping
from psychotact.session.observer import SimulatedObserver, neighbours
from psychotact.session.plan import pads_plan, restrict

MAPPING = default_mapping()


def _confusions(task: str, *, keep: float = 1.0, n: int = 150, seed: int = 1) -> Counter:
    protocol = protocol_for(task)
    observer = SimulatedObserver(protocol, MAPPING, seed=seed)
    rng = random.Random(seed)
    for c in protocol.classes:  # familiarization
        for _ in range(5):
            observer.learn(c.id, pads_plan(c, MAPPING).changes)
    out: Counter = Counter()
    for c in protocol.classes:
        for _ in range(n):
            plan = pads_plan(c, MAPPING)
            if keep < 1.0:
                plan = restrict(plan, {p for p in plan.pads if rng.random() < keep})
            out[(c.id, observer.answer(plan.changes).class_id)] += 1
    return out


def _accuracy(conf: Counter) -> float:
    return sum(v for (a, b), v in conf.items() if a == b) / sum(conf.values())


def test_errors_go_mostly_to_neighbouring_classes() -> None:
    for task in ("FD", "SiD", "SpD"):
        protocol = protocol_for(task)
        nb = neighbours(protocol)
        conf = _confusions(task)
        near = sum(v for (a, b), v in conf.items() if b in nb[a])
        far = sum(v for (a, b), v in conf.items() if a != b and b not in nb[a])
        assert near > 2 * far, (task, near, far)
        assert 0.6 < _accuracy(conf) < 0.99, task


def test_missing_pads_cost_accuracy() -> None:
    for task in ("SiD", "PD"):
        assert _accuracy(_confusions(task, keep=0.5)) < _accuracy(_confusions(task)) - 0.1


def test_nothing_delivered_is_a_guess_and_answers_repeat_for_a_seed() -> None:
    protocol = protocol_for("FD")
    observer = SimulatedObserver(protocol, MAPPING, seed=5)
    probs = observer.probabilities([])
    assert all(abs(p - 1 / 6) < 1e-9 for p in probs.values())
    plan = pads_plan(protocol.stim_class("ring"), MAPPING)
    a = [SimulatedObserver(protocol, MAPPING, seed=5).answer(plan.changes) for _ in range(2)]
    assert a[0].class_id == a[1].class_id and a[0].response_time_s == a[1].response_time_s
    assert a[0].response_time_s > 0.3


def test_fd_neighbours_follow_the_hand() -> None:
    nb = neighbours(protocol_for("FD"))
    assert set(nb["index"]) == {"thumb", "middle", "palm"}
    assert set(neighbours(protocol_for("HD"))["medium"]) == {"soft", "hard"}
