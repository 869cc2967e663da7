"""``psychotact bench analysis`` runs and reports its figures (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from psychotact.cli import main


def test_bench_analysis_json(capsys: pytest.CaptureFixture) -> None:
    assert main(["bench", "analysis", "--subjects", "4", "--repetitions", "2", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["files"] == 20
    assert figures["rows"] == figures["rows_loaded"] == 4 * 3 * 2 * (6 + 4 + 3 + 4 + 3)
    assert figures["problems"] == 0 and figures["tasks"] == 5
    for key in ("baseline_read_s", "load_s", "analyze_s", "analysis_total_s", "ratio"):
        assert figures[key] > 0
    assert figures["goal_ratio"] == 3.0


def test_bench_refuses_nonsense(capsys: pytest.CaptureFixture) -> None:
    assert main(["bench", "analysis", "--subjects", "0"]) == 2
    assert "at least 1" in capsys.readouterr().err
