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
    for flag, value in (("--minutes", "-1"), ("--minutes", "nan"), ("--speed", "1e30")):
        with pytest.raises(SystemExit) as exit_:  # refused while parsing, in one line
            main(["bench", "soak", flag, value])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"argument {flag}:" in err
