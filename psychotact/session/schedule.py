"""The order of presentations in every phase of a task, from a recorded seed (pure).

Familiarization is *grouped*: class order, a class's presentations together
(or, with ``together=False``, cycling through the classes). Supervised and
validation are *blocked*: shuffled blocks in which every class appears once
before any repeats, optionally without the same class twice in a row across
block boundaries. Each phase draws from its own generator seeded by
(task, phase, seed), so choosing a subset of phases never changes the order of
the others.
"""

from __future__ import annotations

import random
import secrets
from collections.abc import Sequence
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from psychotact.errors import InputError
from psychotact.model.protocol import PHASE_ORDER, PhaseId, Protocol, TaskId

Order = Literal["grouped", "cycled", "blocked"]
SCHEDULE_VERSION = 1


class PhaseSchedule(BaseModel):
    model_config = ConfigDict(frozen=True)

    phase: PhaseId
    order: Order
    no_immediate_repeats: bool
    stimuli: tuple[str, ...] = Field(min_length=1)

    @property
    def n_trials(self) -> int:
        return len(self.stimuli)

    def block_of(self, index: int) -> int:
        """1-based block of the 1-based scheduled position ``index``."""
        return (index - 1) // self.block_size + 1 if self.order == "blocked" else 1

    @property
    def block_size(self) -> int:
        return len(set(self.stimuli))


class Schedule(BaseModel):
    model_config = ConfigDict(frozen=True)

    schedule_version: int = SCHEDULE_VERSION
    task: TaskId
    seed: int
    repetitions: int
    phases: tuple[PhaseSchedule, ...] = Field(min_length=1)

    @property
    def phase_ids(self) -> tuple[PhaseId, ...]:
        return tuple(p.phase for p in self.phases)

    def phase(self, phase_id: PhaseId | str) -> PhaseSchedule:
        for p in self.phases:
            if p.phase == phase_id:
                return p
        raise KeyError(f"the schedule has no phase {phase_id!r}")

    @property
    def n_trials(self) -> int:
        return sum(p.n_trials for p in self.phases)

    def to_data(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> Schedule:
        return cls.model_validate(data)


def new_seed() -> int:
    return secrets.randbelow(2**31)


def parse_phases(names: Sequence[str] | str | None) -> tuple[PhaseId, ...]:
    """Phase names (comma-separated or a list) in the order given; all three by default."""
    if names is None:
        return PHASE_ORDER
    if isinstance(names, str):
        names = [n for n in names.replace(" ", ",").split(",") if n]
    out: list[PhaseId] = []
    for name in names:
        matches = [p for p in PhaseId if p.value.startswith(name.lower())] if name else []
        if len(matches) != 1:
            known = ", ".join(p.value for p in PhaseId)
            raise InputError(f"unknown phase {name!r} (phases are {known})")
        if matches[0] in out:
            raise InputError(f"phase {matches[0].value} is listed twice")
        out.append(matches[0])
    if not out:
        raise InputError("no phase chosen")
    return tuple(out)


def grouped(class_ids: Sequence[str], reps: int, *, together: bool = True) -> list[str]:
    if together:
        return [c for c in class_ids for _ in range(reps)]
    return [c for _ in range(reps) for c in class_ids]


def blocked(
    class_ids: Sequence[str], reps: int, rng: random.Random, *, no_immediate_repeats: bool
) -> list[str]:
    out: list[str] = []
    for _ in range(reps):
        block = list(class_ids)
        rng.shuffle(block)
        if no_immediate_repeats and out and len(block) > 1 and block[0] == out[-1]:
            # Swap the repeat with a later member: the block stays a permutation.
            k = rng.randrange(1, len(block))
            block[0], block[k] = block[k], block[0]
        out.extend(block)
    return out


def phase_rng(task: TaskId, phase: PhaseId, seed: int) -> random.Random:
    return random.Random(f"psychotact:{task.value}:{phase.value}:{seed}")


def make_schedule(
    protocol: Protocol,
    phases: Sequence[PhaseId] | None = None,
    seed: int | None = None,
    *,
    repetitions: int | None = None,
    familiarization_order: Order | None = None,
) -> Schedule:
    """The whole schedule of a session of one task.

    ``familiarization_order`` overrides the protocol's order for that phase
    (``grouped``, ``cycled`` or ``blocked``).
    """
    seed = new_seed() if seed is None else int(seed)
    reps = protocol.repetitions if repetitions is None else int(repetitions)
    if reps < 1:
        raise InputError(f"repetitions must be at least 1, got {reps}")
    wanted = PHASE_ORDER if phases is None else tuple(phases)
    out: list[PhaseSchedule] = []
    for phase_id in wanted:
        try:
            spec = protocol.phase(phase_id)
        except KeyError:
            raise InputError(
                f"the {protocol.task.value} protocol has no {phase_id} phase"
            ) from None
        order: Order = spec.order
        if phase_id == PhaseId.FAMILIARIZATION and familiarization_order is not None:
            order = familiarization_order
        if order == "blocked":
            rng = phase_rng(protocol.task, phase_id, seed)
            stimuli = blocked(
                protocol.class_ids, reps, rng, no_immediate_repeats=spec.no_immediate_repeats
            )
        else:
            stimuli = grouped(protocol.class_ids, reps, together=order == "grouped")
        out.append(
            PhaseSchedule(
                phase=phase_id,
                order=order,
                no_immediate_repeats=spec.no_immediate_repeats,
                stimuli=tuple(stimuli),
            )
        )
    return Schedule(task=protocol.task, seed=seed, repetitions=reps, phases=tuple(out))
