"""``psychotact subject-view`` without a session, or with a bad id: one line, an exit code."""

from __future__ import annotations

import pytest

from psychotact.cli import main


def test_no_session_running_is_one_line_exit_1(data_dir, capsys: pytest.CaptureFixture) -> None:
    assert main(["subject-view", "--plain"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no session is running on" in err
    assert main(["subject-view", "--subject", "sub-07"]) == 1
    assert "no session of sub-07 is running" in capsys.readouterr().err


def test_a_malformed_subject_id_is_bad_input(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["subject-view", "--subject", "../x"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "letters and digits" in err
