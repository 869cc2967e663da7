"""LSL is a side channel: without pylsl, or with outlets that fail or hang, a session says
so in a line and loses nothing (issue 15 point 3)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path
from typing import Any

import pytest

from psychotact.cli import main
from psychotact.lsl import outlets
from psychotact.session import lsl as session_lsl
from tests.lsl.fakelsl import FakeLsl

ARGS = ["session", "--subject", "S1", "--task", "PD", "--observer", "sim:3", "--seed", "5"]
ARGS += ["--amplitude", "2", "--repetitions", "1", "--phases", "val", "--lsl"]


@pytest.fixture
def subject(data_dir: Path) -> Path:
    assert main(["subject", "new", "S1"]) == 0
    return data_dir / "sub-S1"


def _fake(monkeypatch: pytest.MonkeyPatch, mode: str) -> FakeLsl:
    fake = FakeLsl(mode)
    monkeypatch.setattr(outlets, "load_pylsl", lambda: fake.module)
    monkeypatch.setattr(session_lsl, "load_pylsl", lambda: fake.module)
    return fake


def _rows(subject: Path) -> list[dict[str, str]]:
    tsv = subject / "ses-01" / "beh" / "sub-S1_ses-01_task-PD_beh.tsv"
    with tsv.open(newline="") as f:
        return list(csv.DictReader(f, delimiter="\t"))


def test_without_pylsl_the_option_says_how_to_install_it(
    subject: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl raises ImportError
    assert main(ARGS) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        "psychotact: --lsl: LSL needs pylsl: pip install 'psychotact[lsl]'"
    ]
    assert not (subject / "ses-01").exists()  # refused before anything was written


def test_the_setting_alone_asks_for_pylsl_too(
    subject: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    (tmp_path / "settings.toml").write_text("[lsl]\nenabled = true\n", encoding="utf-8")
    monkeypatch.setitem(sys.modules, "pylsl", None)
    assert main([a for a in ARGS if a != "--lsl"]) == 2
    assert "pip install 'psychotact[lsl]'" in capsys.readouterr().err


@pytest.mark.parametrize("speed", ["5", "max"])
def test_lsl_refuses_an_accelerated_clock(
    subject: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], speed: str
) -> None:
    _fake(monkeypatch, "ok")
    assert main([*ARGS, "--speed", speed]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "LSL needs real time: leave out --speed" in err[0]
    assert not (subject / "ses-01").exists()


@pytest.mark.parametrize("mode", ["raise", "hang"])
def test_failing_or_hanging_outlets_lose_no_row(
    subject: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    mode: str,
) -> None:
    fake = _fake(monkeypatch, mode)
    monkeypatch.setattr(outlets, "LINGER_S", 0.0)
    try:
        assert main(ARGS) == 0
    finally:
        fake.release.set()
    rows = _rows(subject)
    assert len(rows) == 3 and all(r["valid"] == "1" and r["response"] != "n/a" for r in rows)
    out = capsys.readouterr().out
    said = "LSL push failed" if mode == "raise" else "LSL push did not finish"
    assert f"warning: {said}" in out
    assert "complete: 3 rows" in out


def test_markers_follow_the_session_in_order(
    subject: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = _fake(monkeypatch, "ok")
    monkeypatch.setattr(outlets, "LINGER_S", 0.0)
    assert main(ARGS) == 0
    markers = [(json.loads(d[0]), t) for name, d, t in fake.pushed if name == "psychotact-markers"]
    events = [m["event"] for m, _ in markers]
    trial = ["stimulus_on", "stimulus_off", "response"]
    assert events == ["session_start", "phase_start", *trial * 3, "phase_end", "session_end"]
    stamps = [t for _, t in markers]
    assert stamps == sorted(stamps)  # pushed in time order
    sidecar = subject / "ses-01" / "beh" / "sub-S1_ses-01_task-PD_beh.json"
    pair = json.loads(sidecar.read_text())["psychotact"]["Clock"][-1]
    responses = [x for x in markers if x[0]["event"] == "response"]
    for (m, t), row in zip(responses, _rows(subject), strict=True):
        answer = float(row["offset"]) + float(row["response_time"])
        assert abs(t - (pair["LSL"] + answer - pair["SessionTime"])) < 0.001
        assert m["session_time"] == pytest.approx(answer, abs=0.001)
    stim = [(d, t) for name, d, t in fake.pushed if name == "psychotact-stim"]
    assert stim and all(len(d) == 64 for d, _ in stim)


def test_the_live_eskin_streams_as_it_is_read(
    subject: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    fake = _fake(monkeypatch, "ok")
    monkeypatch.setattr(outlets, "LINGER_S", 0.0)
    made: list[outlets.Outlets] = []
    tapped = {"samples": 0}
    init, live_block = outlets.Outlets.__init__, session_lsl.SessionLsl.live_block

    def keep(self: outlets.Outlets, *args: Any, **kw: Any) -> None:
        init(self, *args, **kw)
        made.append(self)

    def count(self: session_lsl.SessionLsl, volts: Any, host_t: Any) -> None:
        tapped["samples"] += len(volts)
        live_block(self, volts, host_t)

    monkeypatch.setattr(outlets.Outlets, "__init__", keep)
    monkeypatch.setattr(session_lsl.SessionLsl, "live_block", count)
    assert main([*ARGS, "--source", "live"]) == 0
    blocks = [(d, t) for name, d, t in fake.pushed if name == "psychotact-eskin"]
    assert blocks and all(d.ndim == 2 and d.shape[1] == 64 for d, _ in blocks)
    stamps = [t for _, t in blocks]
    assert stamps == sorted(stamps)
    # every sample the reader read while LSL was on was pushed, but what the bounded
    # queue dropped (QUEUE_ITEMS), which is counted and said
    (out,) = made
    pushed = sum(len(d) for d, _ in blocks)
    assert pushed + out.lost["eskin"] == tapped["samples"] > 0
    said = "LSL could not keep up" in capsys.readouterr().out
    assert said == (out.lost["eskin"] > 0), out.lost
    markers = [(json.loads(d[0]), t) for name, d, t in fake.pushed if name == "psychotact-markers"]
    onsets = [t for m, t in markers if m["event"] == "stimulus_on"]
    # one marker a presentation: the 3 trials, and any a busy machine held up (its row
    # invalid, "held up", the trial presented again: a loaded machine may make one)
    rows = _rows(subject)
    assert sum(r["valid"] == "1" for r in rows) == 3, rows
    assert all("held up" in r["invalid_reason"] for r in rows if r["valid"] != "1"), rows
    assert len(onsets) == len(rows) and all(stamps[0] < t < stamps[-1] for t in onsets)
