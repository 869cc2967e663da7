"""The official BIDS validator accepts ``psychotact export bids`` output.

Two builds of the validator: ``bids-validator-deno`` from PyPI (in the test extra; it
ships its own deno, so it runs offline and without Node.js: the one CI relies on), and
the npm one (``bids-validator``) when the machine has Node.js, installed into a cache
folder outside the repository and reused between runs (``PSYCHOTACT_BIDS_VALIDATOR_CACHE``
overrides where). The export holds trial logs, calibrations and a session's recordings
(e-skin physio, the second run of a resumed session, a cut-off file, stimulation events).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from psychotact.analysis.synthetic import generate_study
from psychotact.cli import main
from psychotact.eskin.physio import read_physio

VERSION = "1.15.0"


def _npm_validator() -> Path:
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("Node.js (node and npm) is not installed: the npm BIDS validator cannot run")
    base = Path(
        os.environ.get("PSYCHOTACT_BIDS_VALIDATOR_CACHE", Path.home() / ".cache" / "psychotact")
    )
    prefix = base / f"bids-validator-{VERSION}"
    exe = prefix / "node_modules" / ".bin" / "bids-validator"
    if not exe.exists():
        prefix.mkdir(parents=True, exist_ok=True)
        done = subprocess.run(
            [
                npm,
                "install",
                "--prefix",
                str(prefix),
                "--no-audit",
                "--no-fund",
                f"bids-validator@{VERSION}",
            ],
            capture_output=True,
            text=True,
            timeout=900,
            check=False,
        )
        assert done.returncode == 0, f"npm install bids-validator failed:\n{done.stderr[-2000:]}"
    return exe


def _deno_validator() -> Path:
    exe = Path(sys.executable).parent / "bids-validator-deno"
    found = exe if exe.exists() else shutil.which("bids-validator-deno")
    # It is in the test extra: missing means a broken install, never a skip.
    assert found, "bids-validator-deno is not installed: pip install -e '.[test]'"
    return Path(found)


def _errors(report: dict) -> list[tuple[str, str | None]]:
    issues = report["issues"]
    if "errors" in issues:  # the npm validator
        return [(e["key"], e.get("reason")) for e in issues["errors"]]
    return [
        (i["code"], f"{i.get('location')}: {i.get('subCode') or i.get('issueMessage', '')}")
        for i in issues["issues"]
        if i["severity"] == "error"
    ]


def _study_with_recordings(root: Path) -> None:
    generate_study(root, 3, seed=5)
    (root / "sub-S001" / "subject.toml").write_text(
        'schema_version = 1\nid = "S001"\nage = 40\nhandedness = "R"\n', encoding="utf-8"
    )
    cal = root / "sub-S002" / "calibration"
    cal.mkdir()
    (cal / "20261214T090000Z.toml").write_text(
        "schema_version = 1\n[device]\nlimit_ma = 8.0\n", encoding="utf-8"
    )
    assert main(["subject", "new", "R1"]) == 0
    args = ["session", "--subject", "R1", "--task", "FD", "--observer", "sim:1"]
    args += ["--amplitude", "2", "--repetitions", "1", "--stimulator", "sim://"]
    assert main([*args, "--speed", "max", "--phases", "familiarization"]) == 0
    beh = root / "sub-R1" / "ses-01" / "beh"
    first = beh / "sub-R1_ses-01_task-FD_recording-eskin_physio.tsv.gz"
    # a second run, cut off as a killed session leaves it (no end of the gzip stream)
    second = beh / "sub-R1_ses-01_task-FD_run-2_recording-eskin_physio.tsv.gz"
    second.write_bytes(first.read_bytes()[:-20])
    sidecar = json.loads(first.with_name(first.name.replace(".tsv.gz", ".json")).read_text())
    sidecar["StartTime"] += 100.0
    second.with_name(second.name.replace(".tsv.gz", ".json")).write_text(json.dumps(sidecar))


@pytest.mark.parametrize("validator", ["deno", "npm"])
def test_official_validator_accepts_the_export(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, validator: str
) -> None:
    exe = _deno_validator() if validator == "deno" else _npm_validator()
    root = tmp_path / "data"
    monkeypatch.setenv("PSYCHOTACT_DATA_DIR", str(root))  # the session records into it
    _study_with_recordings(root)
    out = tmp_path / "bids"
    assert main(["export", "bids", str(root), "--out", str(out), "--author", "Lab"]) == 0
    done = subprocess.run(
        [str(exe), str(out), "--json"], capture_output=True, text=True, timeout=600, check=False
    )
    report = json.loads(done.stdout)
    assert _errors(report) == []
    assert done.returncode == 0
    assert (out / "derivatives" / "psychotact-calibration" / "sub-S002").is_dir()
    assert sorted(report["summary"]["subjects"]) == ["R1", "S001", "S002", "S003"]
    assert sorted(report["summary"]["tasks"]) == ["FD", "HD", "PD", "SiD", "SpD"]
    beh = out / "sub-R1" / "ses-01" / "beh"
    assert (beh / "sub-R1_ses-01_task-FD_events.tsv").is_file()
    run1 = read_physio(beh / "sub-R1_ses-01_task-FD_recording-eskin_physio.tsv.gz")
    run2 = read_physio(beh / "sub-R1_ses-01_task-FD_run-2_recording-eskin_physio.tsv.gz")
    assert run1.complete and run2.complete  # the cut-off run was closed on export
    assert 0 < len(run2.volts) <= len(run1.volts)
    src = read_physio(root / "sub-R1" / "ses-01" / "beh" / run1.path.name)
    assert run1.start == src.start  # StartTime carried: the trial log's onset zero
    assert run2.start == pytest.approx(src.start + 100.0)
