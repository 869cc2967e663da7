"""The calibration run over all cathode pads: a pure state machine.

A run holds the pad order, every pad's cap and the method-of-limits state of
the pad in progress. It moves on by *actions*, each a plain value: a response
to the current presentation, "redo" a pad, "skip" the current pad. The run
is a function of its ``RunPlan`` and its actions, so an interrupted run is
resumed by replaying the actions recorded so far (``CalibrationRun.replay``).

Seeds for the fast preset come from pads already measured in this run (the
neighbours on the same electrode, else that electrode, else any pad), or
from an earlier calibration of this pad shifted by how this run differs.
"""

from __future__ import annotations

import random
import statistics
from dataclasses import dataclass, field
from enum import StrEnum

from psychotact.calibration.limits import (
    LimitsSettings,
    PadLimits,
    PadResult,
    PadStatus,
    Presentation,
    Response,
    floor_to_device,
)
from psychotact.model.forearm import pad_position


class Order(StrEnum):
    ELECTRODE = "electrode"  # V1, V2, D1, D2, each row by row
    SHUFFLED = "shuffled"


def pad_order(pads: tuple[int, ...], order: Order, seed: int = 0) -> tuple[int, ...]:
    ordered = tuple(sorted(pads))
    if order == Order.SHUFFLED:
        shuffled = list(ordered)
        random.Random(f"psychotact-order-{seed}").shuffle(shuffled)
        return tuple(shuffled)
    return ordered


@dataclass(frozen=True)
class RunPlan:
    """Everything that decides a run besides the actions."""

    pads: tuple[int, ...]  # in presentation order
    settings: LimitsSettings
    caps_ma: dict[int, float]  # the stricter of global, device and pad caps
    prior_ma: dict[int, float] = field(default_factory=dict)  # earlier thresholds

    def __post_init__(self) -> None:
        missing = [p for p in self.pads if p not in self.caps_ma]
        if missing:
            raise ValueError(f"no cap for pad(s) {missing}")
        if len(set(self.pads)) != len(self.pads):
            raise ValueError("a pad is listed twice")


class ActionKind(StrEnum):
    RESPOND = "respond"
    REDO = "redo"
    SKIP = "skip"


@dataclass(frozen=True)
class Action:
    kind: ActionKind
    response: Response | None = None
    pad: int | None = None  # for redo
    t_s: float = 0.0

    @staticmethod
    def respond(response: Response, t_s: float = 0.0) -> Action:
        return Action(ActionKind.RESPOND, response=response, t_s=t_s)


class CalibrationRun:
    def __init__(self, plan: RunPlan) -> None:
        self.plan = plan
        grid = plan.settings.grid_ma
        self.caps_ma = {p: floor_to_device(c, grid) for p, c in plan.caps_ma.items()}
        self.results: dict[int, PadResult] = {}
        self.actions: list[Action] = []
        self.history: list[PadResult] = []  # every finished attempt, redone ones included
        self._queue: list[int] = list(plan.pads)
        self._current: PadLimits | None = None
        self._start_next()

    @classmethod
    def replay(cls, plan: RunPlan, actions: list[Action]) -> CalibrationRun:
        run = cls(plan)
        for action in actions:
            run.apply(action)
        return run

    # --- reading the state ---
    @property
    def done(self) -> bool:
        return self._current is None

    @property
    def current(self) -> PadLimits | None:
        return self._current

    @property
    def current_pad(self) -> int | None:
        return self._current.pad if self._current else None

    @property
    def remaining(self) -> tuple[int, ...]:
        """Pads still to do, the current one first."""
        head = (self._current.pad,) if self._current else ()
        return head + tuple(self._queue)

    def next_presentation(self) -> Presentation | None:
        return self._current.next_presentation() if self._current else None

    def presentations_done(self) -> int:
        return sum(1 for a in self.actions if a.kind == ActionKind.RESPOND)

    # --- moving on ---
    def apply(self, action: Action) -> None:
        if action.kind == ActionKind.RESPOND:
            assert action.response is not None
            self.record(action.response, action.t_s)
        elif action.kind == ActionKind.REDO:
            assert action.pad is not None
            self.redo(action.pad, action.t_s)
        else:
            self.skip(action.t_s)

    def record(self, response: Response, t_s: float = 0.0) -> None:
        if self._current is None:
            raise ValueError("the run is finished; there is nothing to answer")
        self._current.record(response, t_s)
        self.actions.append(Action.respond(response, t_s))
        pad = self._current.pad
        self.caps_ma[pad] = self._current.cap_ma  # discomfort lowers it, for good
        if self._current.done:
            self._finish(self._current.result())

    def skip(self, t_s: float = 0.0) -> None:
        if self._current is None:
            raise ValueError("the run is finished; there is no pad to skip")
        self.actions.append(Action(ActionKind.SKIP, t_s=t_s))
        r = self._current.result()
        self._finish(
            PadResult(
                r.pad,
                PadStatus.SKIPPED,
                None,
                None,
                r.transitions_ma,
                r.cap_ma,
                r.discomfort_ma,
                r.trials,
            )
        )

    def redo(self, pad: int, t_s: float = 0.0) -> None:
        """Start ``pad`` again: the current pad at once, a finished one next."""
        if pad not in self.plan.pads:
            raise ValueError(f"pad {pad} is not in this run")
        self.actions.append(Action(ActionKind.REDO, pad=pad, t_s=t_s))
        if self._current is not None and self._current.pad == pad:
            self.history.append(self._current.result())  # its presentations stay on record
            self._queue.insert(0, pad)
            self._start_next()
            return
        if pad in self._queue:
            return  # not started yet: nothing to redo
        self.results.pop(pad, None)
        self._queue.insert(0, pad)
        if self._current is None:
            self._start_next()

    # --- inside ---
    def _finish(self, result: PadResult) -> None:
        self.results[result.pad] = result
        self.history.append(result)
        self._start_next()

    def _start_next(self) -> None:
        self._current = None
        while self._queue:
            limits = self._new_limits(self._queue.pop(0))
            if not limits.done:
                self._current = limits
                return
            # Nothing can be presented (its cap is below the lowest amplitude).
            self.results[limits.pad] = limits.result()
            self.history.append(limits.result())

    def _new_limits(self, pad: int) -> PadLimits:
        seed = self.seed_for(pad) if self.plan.settings.seeded else None
        return PadLimits(pad, self.plan.settings, self.caps_ma[pad], seed)

    def measured(self) -> dict[int, float]:
        return {
            p: r.threshold_ma
            for p, r in self.results.items()
            if r.status == PadStatus.MEASURED and r.threshold_ma is not None
        }

    def seed_for(self, pad: int) -> float | None:
        """Where a seeded series starts: this session's neighbours first (the most
        accurate guess), else the earlier calibration of this pad shifted by how
        this session differs so far, else anything measured, else the raw earlier value."""
        measured = self.measured()
        prior = self.plan.prior_ma
        name, row, col = pad_position(pad)
        same_electrode = {p: t for p, t in measured.items() if pad_position(p)[0] == name}
        near = [
            t
            for p, t in same_electrode.items()
            if max(abs(pad_position(p)[1] - row), abs(pad_position(p)[2] - col)) == 1
        ]
        shifts = [measured[p] - prior[p] for p in measured if p in prior]
        shifted = [prior[pad] + statistics.median(shifts)] if pad in prior and shifts else []
        for group in (near, shifted, list(same_electrode.values()), list(measured.values())):
            if group:
                # The median: one bad neighbour (a false alarm) must not drag the seed.
                return statistics.median(group)
        return prior.get(pad)
