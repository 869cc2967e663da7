"""``psychotact bench ui``: every figure is there and every press showed (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from psychotact.cli import main


def test_bench_ui_json(capsys) -> None:
    assert main(["bench", "ui", "--presses", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["presses"] == 2
    for key in ("key_to_screen_ms", "key_to_screen_still_ms"):
        assert set(out[key]) == {"p50", "p99", "max", "missed", "cpu_p50", "cpu_p99"}
        assert out[key]["missed"] == 0  # the noise view's title reached the screen each time
    assert out["stream_rate_hz"] > 0 and isinstance(out["frames_dropped"], int)
    assert out["goals"]["key_to_screen_p99_ms_below"]["goal"] == 50.0


def test_bench_ui_bad_presses(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "ui", "--presses", "0"])
    assert exc.value.code == 2 and "--presses" in capsys.readouterr().err
