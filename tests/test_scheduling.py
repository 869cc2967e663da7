"""The suite's xdist scheduler (tests/scheduling.py): every test once, long ones first,
a ``TOGETHER`` module never split, by a deal or a steal."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest

from tests import scheduling
from tests.scheduling import LongFirstScheduling, deal

COLLECTION = [
    *(f"tests/a.py::t{i}" for i in range(6)),
    *(f"tests/paper.py::t{i}" for i in range(5)),
    *(f"tests/b.py::t{i}[x]" for i in range(6)),
    "tests/c.py::slow",
    *(f"tests/d.py::t{i}" for i in range(30)),
]


@pytest.fixture(autouse=True)
def _table(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(
        scheduling,
        "LONG",
        {"tests/paper.py": 40.0, "tests/c.py::slow": 60.0, "tests/b.py::t3": 20.0},
    )
    monkeypatch.setattr(scheduling, "TOGETHER", frozenset({"tests/paper.py"}))


def test_every_test_is_dealt_once_the_long_first_a_together_module_whole() -> None:
    queues = deal(COLLECTION, 3)
    assert sorted(i for q in queues for i in q) == list(range(len(COLLECTION)))
    firsts = {COLLECTION[q[0]] for q in queues}
    assert firsts == {"tests/c.py::slow", "tests/paper.py::t0", "tests/b.py::t3[x]"}
    paper = next(q for q in queues if COLLECTION[q[0]].startswith("tests/paper.py"))
    assert [COLLECTION[i] for i in paper[:5]] == [f"tests/paper.py::t{i}" for i in range(5)]
    assert all(not COLLECTION[i].startswith("tests/paper.py") for i in paper[5:])


@dataclass(eq=False)
class Node:
    name: str
    shutting_down: bool = False
    got: list[int] = field(default_factory=list)
    steals: list[list[int]] = field(default_factory=list)

    @property
    def gateway(self) -> SimpleNamespace:
        return SimpleNamespace(id=self.name)

    def send_runtest_some(self, indices: list[int]) -> None:
        self.got.extend(indices)

    def send_steal(self, indices: list[int]) -> None:
        self.steals.append(list(indices))

    def shutdown(self) -> None:
        self.shutting_down = True


def _scheduler(nodes: list[Node]) -> LongFirstScheduling:
    sched = LongFirstScheduling.__new__(LongFirstScheduling)  # (xdist's __init__ reads --tx)
    sched.numnodes = len(nodes)
    sched.node2collection, sched.node2pending, sched.pending = {}, {}, []
    sched.collection, sched.log = None, lambda *a: None
    sched.steal_requested_from_node = None
    for n in nodes:
        sched.add_node(n)  # type: ignore[arg-type]
        sched.add_node_collection(n, COLLECTION)  # type: ignore[arg-type]
    return sched


def test_a_steal_that_would_split_the_module_takes_from_after_it() -> None:
    busy, idle = Node("gw0"), Node("gw1")
    sched = _scheduler([busy, idle])
    sched.collection = COLLECTION
    a, p = [COLLECTION.index(f"tests/a.py::t{i}") for i in range(6)], list(range(6, 11))
    sched.node2pending[busy] = [a[0], a[1], a[2], p[0], p[1], p[2], p[3], a[3], a[4], a[5]]  # type: ignore[index]
    sched.check_schedule()  # xdist's cut: the last 5, from inside the module
    assert busy.steals == [[a[3], a[4], a[5]]]


def test_a_run_of_the_scheduler_runs_each_test_once_and_never_splits_the_module() -> None:
    """Three fake workers run their queues one test at a time; an idle one steals. Each
    test completes once, on one worker, and the paper module's five on the same one."""
    nodes = [Node(f"gw{k}") for k in range(3)]
    sched = _scheduler(nodes)
    sched.schedule()
    ran: dict[int, str] = {}
    for _ in range(10 * len(COLLECTION)):
        if sched.tests_finished and not any(sched.node2pending.values()):
            break  # (a worker told to shut down still runs the test it holds)
        for n in nodes:
            for steal in n.steals:  # a worker gives back what it has not started
                sched.remove_pending_tests_from_node(n, steal)  # type: ignore[arg-type]
            n.steals.clear()
            pending = sched.node2pending.get(n)  # type: ignore[call-overload]
            if pending:
                i = pending[0]
                assert i not in ran, COLLECTION[i]
                ran[i] = n.name
                sched.mark_test_complete(n, i)  # type: ignore[arg-type]
    assert sorted(ran) == list(range(len(COLLECTION)))
    paper = {ran[i] for i, nodeid in enumerate(COLLECTION) if nodeid.startswith("tests/paper")}
    assert len(paper) == 1, paper
    assert len(set(ran.values())) == 3  # the work was shared
