"""A generated five-subject study reproduces a table computed by hand.

PD accuracies: A 13/15, B 14/15, C 12/15, D 9/15, E 11/12 (E's 3 invalid trials are not
scored). In sixtieths: 52 56 48 36 55, sum 247, mean 247/300 = 0.823333. Deviations
2.6 6.6 -1.4 -13.4 5.6 (/60), squares sum 263.2/3600, SD (ddof 1) = sqrt(65.8)/60.
Pooled counts: [21 3 0] [2 19 3] [0 5 19]; 72 trials; 13 errors, all to a neighbouring
closure level; expected by chance (3 * 1/2 + 5 * 1 + 5 * 1/2) / 13 = 9/13.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from psychotact.analysis.loading import load_study
from psychotact.analysis.synthetic import write_trial_log
from psychotact.analysis.tables import analyze
from psychotact.model.protocol import TaskId
from tests.analysis.study_fixture import rows_from_counts, write_study


@pytest.fixture
def result(tmp_path: Path):
    study = load_study([write_study(tmp_path / "study")])
    assert study.problems == []
    return analyze(study.trials, n_permutations=50)


def test_pd_row_matches_hand_computation(result) -> None:
    pd_row = result.summary.set_index("task").loc["PD"]
    assert pd_row["n_subjects"] == 5
    assert pd_row["n_classes"] == 3
    assert pd_row["chance"] == pytest.approx(1 / 3)
    assert pd_row["n_trials"] == 72
    assert pd_row["accuracy_mean"] == pytest.approx(247 / 300)
    assert pd_row["accuracy_sd"] == pytest.approx(math.sqrt(65.8) / 60)
    # equal presentations per class, so balanced accuracy equals accuracy per subject
    assert pd_row["balanced_accuracy_mean"] == pytest.approx(247 / 300)
    assert pd_row["balanced_accuracy_sd"] == pytest.approx(math.sqrt(65.8) / 60)
    assert pd_row["pooled_accuracy"] == pytest.approx(59 / 72)
    assert pd_row["n_errors"] == 13
    assert pd_row["near_miss_share"] == pytest.approx(1.0)
    assert pd_row["near_miss_expected"] == pytest.approx(9 / 13)


def test_pooled_matrices(result) -> None:
    assert result.confusion["PD"].tolist() == [[21, 3, 0], [2, 19, 3], [0, 5, 19]]
    norm = result.confusion_frame("PD", normalised=True)
    assert list(norm.columns) == ["stimulus", "close70", "close85", "close100"]
    assert norm.iloc[:, 1:].to_numpy() == pytest.approx(
        np.array([[21, 3, 0], [2, 19, 3], [0, 5, 19]]) / 24
    )


def test_per_subject_rows(result) -> None:
    rows = result.per_subject[result.per_subject["task"] == "PD"].set_index("subject")
    assert list(rows.index) == ["A", "B", "C", "D", "E"]
    assert rows["n_trials"].tolist() == [15, 15, 15, 15, 12]
    assert rows["accuracy"].tolist() == pytest.approx([13 / 15, 14 / 15, 12 / 15, 9 / 15, 11 / 12])
    assert rows.loc["E", "n_invalid"] == 3
    assert rows.loc["D", "p_vs_chance"] < 0.05


def test_one_subject_task_has_undefined_sd_and_unanswered_class(result) -> None:
    hd = result.summary.set_index("task").loc["HD"]
    assert hd["n_subjects"] == 1
    assert math.isnan(hd["accuracy_sd"])
    assert any("HD: only one subject" in n for n in result.notes)
    frame = result.confusion_frame("HD", normalised=True)
    assert frame["hard"].tolist() == [0.0, 0.0, 0.0]  # never answered, still a column
    assert frame.iloc[2, 1:].tolist() == [0.0, 1.0, 0.0]
    recall = result.per_class.query("task == 'HD' and subject == 'A'")["recall"].tolist()
    assert recall == [1.0, 1.0, 0.0]


def test_subject_without_validation_trials_is_left_out_with_a_note(result) -> None:
    assert "F" not in set(result.per_subject["subject"])
    assert "sub-F PD: no answered validation trials (valid only); left out" in result.notes


def test_phase_and_validity_are_selectable(tmp_path: Path) -> None:
    study = load_study([write_study(tmp_path / "study")])
    fam = analyze(study.trials, phase="familiarization", tasks=["PD"], n_permutations=0)
    assert fam.summary.loc[0, "accuracy_mean"] == 1.0
    everything = analyze(study.trials, valid_only=False, tasks=["PD"], n_permutations=0)
    e = everything.per_subject.set_index("subject").loc["E"]
    assert (e["n_trials"], e["n_correct"]) == (15, 11)


def test_learning_table(result) -> None:
    learning = result.learning
    a = learning[(learning["task"] == "PD") & (learning["subject"] == "A")]
    assert a["phase"].tolist() == ["familiarization", "validation"]
    assert a["accuracy"].tolist() == pytest.approx([1.0, 13 / 15])


def test_two_sessions_of_a_subject_are_pooled_and_said_so(tmp_path: Path) -> None:
    root = write_study(tmp_path / "study")
    write_trial_log(
        root, "A", "02", "PD", rows_from_counts(TaskId.PD, [[1, 0, 0]] * 3, "validation")
    )
    result = analyze(load_study([root]).trials, tasks=["PD"], n_permutations=0)
    a = result.per_subject.set_index("subject").loc["A"]
    assert (a["n_sessions"], a["n_trials"], a["n_correct"]) == (2, 18, 14)
    assert "sub-A PD: 2 sessions, pooled" in result.notes
