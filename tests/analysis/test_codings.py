"""Analyze by coding: the column, rows per task and coding, and the paired comparison."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from psychotact.analysis.loading import load_study
from psychotact.analysis.report import write_outputs
from psychotact.analysis.synthetic import generate_study
from psychotact.analysis.tables import analyze, paired_codings
from psychotact.model.protocol import TaskId


def _recode(paths: list[Path], scheme: str, **params: object) -> None:
    for tsv in paths:
        side = tsv.with_suffix(".json")
        data = json.loads(side.read_text())
        data["psychotact"]["Coding"] = {"Scheme": scheme, "Parameters": params, "SHA256": "x"}
        side.write_text(json.dumps(data))


def test_one_coding_is_a_column_and_no_comparison(tmp_path: Path) -> None:
    generate_study(tmp_path, 3, tasks=[TaskId.FD], seed=0)
    result = analyze(load_study([tmp_path]).trials, n_permutations=10)
    assert list(result.summary["coding"]) == ["latched"]  # no record: latched, as it was
    assert set(result.per_subject["coding"]) == {"latched"}
    assert result.by_coding.empty and paired_codings(result) == []


def test_two_codings_of_one_task_give_rows_per_coding_and_a_paired_test(tmp_path: Path) -> None:
    generate_study(tmp_path, 4, tasks=[TaskId.HD], seed=0, session="01")
    second = generate_study(tmp_path, 4, tasks=[TaskId.HD], seed=7, session="02")
    _recode(second, "intensity", carrier="width")
    result = analyze(load_study([tmp_path]).trials, n_permutations=10)
    assert list(result.summary["coding"]) == ["all"]
    assert list(result.by_coding["coding"]) == ["intensity-width", "latched"]
    by = result.per_subject_by_coding
    assert len(by) == 8 and set(by["coding"]) == {"intensity-width", "latched"}
    (pair,) = paired_codings(result)
    assert (pair.task, pair.first, pair.second) == ("HD", "intensity-width", "latched")
    wide = by.pivot_table(index="subject", columns="coding", values="accuracy")
    expected = (wide["latched"] - wide["intensity-width"]).to_numpy()
    assert list(pair.differences) == list(expected) and len(pair.subjects) == 4
    assert 0.0 < pair.p_wilcoxon <= 1.0

    out = tmp_path / "out"
    write_outputs(result, out, sources=[str(tmp_path)], problems=[], figures=False)
    summary = pd.read_csv(out / "summary.tsv", sep="\t")
    assert list(summary["coding"]) == ["all", "intensity-width", "latched"]
    per_subject = pd.read_csv(out / "per_subject.tsv", sep="\t")
    assert per_subject.columns[1] == "coding" and len(per_subject) == 4 + 8
    report = (out / "report.md").read_text()
    assert "## Codings compared (paired)" in report
    assert "intensity-width → latched" in report and "Exploratory" in report
