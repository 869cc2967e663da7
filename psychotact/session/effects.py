"""What the session state machine tells its shell to do, and what it reports (pure data)."""

from __future__ import annotations

from dataclasses import dataclass

from psychotact.model.protocol import PhaseId
from psychotact.session.rows import TrialRow


@dataclass(frozen=True)
class Deliver:
    phase: PhaseId
    trial: int
    stimulus: str
    repeat: bool


@dataclass(frozen=True)
class StopStimulus:
    reason: str


@dataclass(frozen=True)
class AppendRow:
    row: TrialRow


@dataclass(frozen=True)
class RemoveLastRow:
    row: TrialRow


@dataclass(frozen=True)
class PhaseFinished:
    summary: PhaseSummary


@dataclass(frozen=True)
class SessionFinished:
    status: str  # "complete" or "aborted"


Effect = Deliver | StopStimulus | AppendRow | RemoveLastRow | PhaseFinished | SessionFinished


@dataclass(frozen=True)
class QueueItem:
    stimulus: str
    scheduled: int | None  # 1-based schedule position, None when re-queued
    requeued_from: int | None = None  # trial number that was marked invalid


@dataclass(frozen=True)
class PhaseSummary:
    phase: PhaseId
    presented: int
    valid: int
    answered: int
    correct: int

    @property
    def accuracy(self) -> float | None:
        return self.correct / self.answered if self.answered else None
