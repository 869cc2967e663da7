"""A small study written from confusion counts, so the expected table can be worked out
by hand (see test_study_table.py)."""

from __future__ import annotations

from pathlib import Path

from psychotact.analysis.synthetic import write_trial_log
from psychotact.model.protocol import CLASS_IDS, TaskId

# PD validation counts per subject, rows = presented (close70 close85 close100).
PD_COUNTS: dict[str, list[list[int]]] = {
    "A": [[5, 0, 0], [1, 4, 0], [0, 1, 4]],  # 13/15
    "B": [[4, 1, 0], [0, 5, 0], [0, 0, 5]],  # 14/15
    "C": [[5, 0, 0], [0, 3, 2], [0, 1, 4]],  # 12/15
    "D": [[3, 2, 0], [1, 3, 1], [0, 2, 3]],  # 9/15
    "E": [[4, 0, 0], [0, 4, 0], [0, 1, 3]],  # 11/12, plus 3 invalid trials below
}
ALL_RIGHT = [[5, 0, 0], [0, 5, 0], [0, 0, 5]]
# HD: one subject only, who never answers "hard".
HD_COUNTS = {"A": [[5, 0, 0], [0, 5, 0], [0, 5, 0]]}


def rows_from_counts(task: TaskId, counts: list[list[int]], phase: str) -> list[dict]:
    ids = CLASS_IDS[task]
    rows = []
    for i, row in enumerate(counts):
        for j, n in enumerate(row):
            rows += [{"phase": phase, "stimulus": ids[i], "response": ids[j]}] * n
    return rows


def write_study(root: Path) -> Path:
    for subject, counts in PD_COUNTS.items():
        rows = rows_from_counts(TaskId.PD, ALL_RIGHT, "familiarization")
        rows += rows_from_counts(TaskId.PD, counts, "validation")
        if subject == "E":  # invalid trials that would change every number if scored
            rows += [
                {
                    "phase": "validation",
                    "stimulus": "close70",
                    "response": "close100",
                    "valid": False,
                }
            ] * 3
        write_trial_log(root, subject, "01", "PD", rows)
    # F has PD logs but no validation trials: left out with a note.
    write_trial_log(root, "F", "01", "PD", rows_from_counts(TaskId.PD, ALL_RIGHT, "supervised"))
    write_trial_log(
        root, "A", "01", "HD", rows_from_counts(TaskId.HD, HD_COUNTS["A"], "validation")
    )
    return root
