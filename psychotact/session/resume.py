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


def way_out(subject: str, task: str) -> str:
    return (
        "nothing was changed; to go on, start a new session "
        f"(psychotact session --subject {subject} --task {task}, without --resume: "
        "a new session number, nothing overwritten)"
    )


def journal_rows(events: Sequence[dict[str, Any]]) -> list[tuple[str, int, bool]]:
    """The rows the journal says the trial log holds: (phase, trial, valid), undos applied."""
    rows: list[tuple[str, int, bool]] = []
    for e in events:
        if e.get("event") == "row":
            rows.append((str(e.get("phase")), int(e.get("trial", 0)), bool(e.get("valid"))))
        elif e.get("event") == "undo" and rows:
            rows.pop()
    return rows


def log_disagreement(rows: Sequence[TrialRow], events: Sequence[dict[str, Any]]) -> str | None:
    """How the trial log differs from what the journal recorded, or None if they agree.

    The log may hold one row more than the journal (the process died between writing
    the row and journaling it), never fewer, and never different ones."""
    expected = journal_rows(events)
    have = [(r.phase.value, r.trial, r.valid) for r in rows]
    for n, (want, got) in enumerate(zip(expected, have, strict=False), start=1):
        if want != got:
            return (
                f"row {n} is {got[0]} trial {got[1]} valid={int(got[2])}, the journal "
                f"recorded {want[0]} trial {want[1]} valid={int(want[2])}"
            )
    if len(have) < len(expected):
        return f"it has {len(have)} rows, the journal recorded {len(expected)}"
    if len(have) > len(expected) + 1:
        return f"it has {len(have)} rows, the journal recorded only {len(expected)}"
    return None
