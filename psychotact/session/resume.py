"""What an interrupted session left behind, and where to pick it up (pure).

The trial log says which trials are done; the journal says whether a
stimulus was under way when the process died (a ``deliver`` event for a trial
that has no row); the sidecar's status says whether the session ended cleanly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from psychotact.session.rows import TrialRow


@dataclass(frozen=True)
class InterruptionFacts:
    during_trial: bool
    phase: str | None  # of the trial under way, when there was one
    trial: int | None
    last_activity: str | None  # wall time of the last journal event
    kind: str  # "crash" or "aborted"


def interruption_facts(
    rows: Sequence[TrialRow], events: Sequence[dict[str, Any]], status: str | None
) -> InterruptionFacts:
    done = {(r.phase.value, r.trial) for r in rows}
    last_deliver = next((e for e in reversed(events) if e.get("event") == "deliver"), None)
    during = False
    phase = trial = None
    if last_deliver is not None:
        key = (last_deliver.get("phase"), last_deliver.get("trial"))
        if key not in done:
            during = True
            phase, trial = key
    last = events[-1].get("wall") if events else None
    return InterruptionFacts(
        during_trial=during,
        phase=phase,
        trial=trial,
        last_activity=last,
        kind="aborted" if status == "aborted" else "crash",
    )
