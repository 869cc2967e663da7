"""A headless simulated session with the subject's screen attached in plain mode (two processes):
no line names the presented class before the answer (but in the list of options), supervised
feedback follows every answer, validation gives none."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
from pathlib import Path

from psychotact.cli import main
from psychotact.files.protocols import protocol_for
from psychotact.subjectview import wire
from tests.subjectview.blind import names_class, options_line
from tests.waiting import wait_for

SUBJECT = "SV"
FD = protocol_for("FD")


def _psychotact(*args: str, **kw: object) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "psychotact", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,  # type: ignore[arg-type]
    )


def _run_attached(data_dir: Path) -> tuple[list[dict], list[dict[str, str]], str]:
    assert main(["subject", "new", SUBJECT]) == 0
    # The view waits for the session, so it attaches during familiarization at the latest
    # (the test checks it did): every supervised and validation trial is seen from its start.
    # Its output goes to files: a full pipe would hold it up.
    view_out, view_err = data_dir.parent / "view.out", data_dir.parent / "view.err"
    with view_out.open("w") as o, view_err.open("w") as e:
        view = subprocess.Popen(
            [sys.executable, "-m", "psychotact", "subject-view", "--plain", "--wait"],
            stdout=o,
            stderr=e,
            text=True,
        )
    session = _psychotact(
        "session",
        "--subject",
        SUBJECT,
        "--task",
        "FD",
        "--observer",
        "sim:3",
        "--speed",
        "50",
        "--amplitude",
        "2",
        "--repetitions",
        "2",
        "--seed",
        "11",
        "--stimulator",
        "sim://",
    )
    path = wire.socket_path(data_dir, SUBJECT)
    try:
        out, err = session.communicate(timeout=300)
        assert session.returncode == 0, out + err
        closed = "psychotact: the session closed; waiting for the next session"
        assert wait_for(lambda: closed in view_err.read_text(), 30), view_err.read_text()
        assert view.poll() is None, "--wait stays for the next session"
        view.send_signal(signal.SIGINT)
        assert view.wait(timeout=30) == 130
        assert view_err.read_text().startswith("psychotact: attached to the session of sub-SV\n")
        lines = view_out.read_text()
    finally:
        for proc in (session, view):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    assert not path.exists(), "the socket is removed when the session ends"
    done = next(line for line in out.splitlines() if line.startswith("complete: "))
    tsv = Path(done.split(" rows in ")[1])
    with tsv.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    return [json.loads(line) for line in lines.splitlines()], rows, out


def test_the_subjects_screen_never_shows_the_answer_before_it_is_logged(data_dir: Path) -> None:
    seen, rows, _ = _run_attached(data_dir)
    assert seen and all(set(m) >= {"t", "phase", "trial", "text", "pads"} for m in seen)
    assert seen[0]["phase"] in (None, "familiarization"), "attached before supervised training"
    options = options_line(FD)
    checked = {"supervised": 0, "validation": 0}
    for row in rows:
        phase, trial, stimulus = row["phase"], int(row["trial"]), row["stimulus"]
        label = FD.stim_class(stimulus).label
        if phase == "familiarization":
            continue
        mine = [m for m in seen if (m["phase"], m["trial"]) == (phase, trial)]
        assert mine, f"no line for {phase} trial {trial}"
        for m in mine:
            assert m["pads"] == [] and m.get("sensors") == [], "no pad activity after learning"
        feedback = [i for i, m in enumerate(mine) if "it was" in m["text"]]
        before = mine[: feedback[0]] if feedback else mine
        for m in before:
            assert not names_class(m["text"], FD, stimulus, options), (phase, trial, m["text"])
        assert any(options in m["text"].split("\n") for m in before), "the answer prompt"
        if row["valid"] == "0":  # not delivered as planned: no answer, presented again later
            assert not feedback, f"invalid {phase} trial {trial} gave feedback"
            continue
        assert row["response"] != "n/a"
        if phase == "supervised":
            assert feedback, f"no feedback after supervised trial {trial}"
            text = mine[feedback[0]]["text"]
            right = "Correct" if row["correct"] == "1" else "Incorrect"
            assert f"{right} — it was {label}." in text, text
        else:
            assert not feedback, f"validation trial {trial} gave feedback"
            for m in mine:
                assert "orrect" not in m["text"]
                for c in FD.classes:
                    assert not names_class(m["text"], FD, c.id, options), m["text"]
            assert "Answer recorded." in mine[-1]["text"]
        checked[phase] += 1
    assert checked == {"supervised": 12, "validation": 12}  # every presentation, once valid
    learning = [m for m in seen if m["phase"] == "familiarization" and m["trial"]]
    assert all("You feel: " in m["text"] for m in learning)
    assert seen[-1]["text"].endswith("The session is complete. Thank you!")


def test_a_killed_session_ends_the_view_with_one_line(data_dir: Path) -> None:
    assert main(["subject", "new", SUBJECT]) == 0
    session = _psychotact(
        "session", "--subject", SUBJECT, "--task", "FD", "--observer", "sim", "--amplitude", "2"
    )  # real time: it is still running when killed
    path = wire.socket_path(data_dir, SUBJECT)
    view: subprocess.Popen[str] | None = None
    try:
        assert wait_for(lambda: wire.answers(path) or session.poll() is not None, 60)
        view = _psychotact("subject-view", "--plain")
        assert view.stdout is not None
        first = json.loads(view.stdout.readline())
        assert first["phase"] == "familiarization"
        session.kill()  # no goodbye, the socket file left behind
        session.wait()
        _, err = view.communicate(timeout=30)
        assert view.returncode == 1
        assert err.strip().splitlines()[-1].startswith("psychotact: lost the session")
        assert "Traceback" not in err
        assert path.exists() and not wire.answers(path)  # stale: the next session replaces it
        again = _psychotact("subject-view", "--plain", "--subject", SUBJECT)
        _, err = again.communicate(timeout=30)
        assert again.returncode == 1 and "no session of sub-SV is running" in err
    finally:
        for proc in (session, view):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
