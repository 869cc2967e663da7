import json

import pytest

from psychotact.cli import main


def test_soak_runs_sessions_and_reports_memory_and_safety(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "soak", "--minutes", "0.5", "--speed", "200", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["sessions"] == 1 and data["errors"] == []
    assert data["trials"] == 90  # one FD session: 6 classes x 5 x 3 phases
    assert data["violations"] == 0
    assert data["rss_end_mb"] > 0 and data["simulated_minutes"] > 0.5


def test_soak_refuses_nonsense(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "soak", "--minutes", "-1"]) == 2
    assert "--minutes" in capsys.readouterr().err
