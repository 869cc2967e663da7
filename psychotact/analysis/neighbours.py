"""Which wrong answers are near misses: the class next to the one presented.

Ordinal tasks (SiD, PD, SpD, HD) have classes on a scale, so the neighbours of a class
are the classes one step up and down. For FD the neighbours are anatomical, from the
hand model (adjacent digits, and the palm next to every digit), because the mapping
puts neighbouring fingers on neighbouring forearm areas.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from psychotact.model.hand import REGION_NEIGHBOURS, Region
from psychotact.model.protocol import CLASS_IDS, TaskId

ORDINAL_TASKS: frozenset[TaskId] = frozenset({TaskId.SiD, TaskId.PD, TaskId.SpD, TaskId.HD})


@cache
def _matrix(task: TaskId) -> np.ndarray:
    ids = CLASS_IDS[task]
    k = len(ids)
    near = np.zeros((k, k), dtype=bool)
    if task in ORDINAL_TASKS:
        for i in range(k - 1):
            near[i, i + 1] = near[i + 1, i] = True
    else:
        for i, a in enumerate(ids):
            for j, b in enumerate(ids):
                near[i, j] = Region(b) in REGION_NEIGHBOURS[Region(a)]
    near.setflags(write=False)
    return near


def neighbour_matrix(task: TaskId | str) -> np.ndarray:
    """k x k booleans: ``[presented, answered]`` is a near miss (diagonal False)."""
    return _matrix(TaskId(task))


def neighbour_rule(task: TaskId | str) -> str:
    if TaskId(task) in ORDINAL_TASKS:
        return "ordinal: one step up or down the class scale"
    return "anatomical: adjacent digits, and the palm next to every digit (hand model)"
