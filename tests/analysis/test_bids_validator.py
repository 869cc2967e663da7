"""The official BIDS validator accepts ``psychotact export bids`` output.

The validator comes from the npm registry (``bids-validator``), installed with the
machine's Node.js into a cache folder outside the repository and reused between runs
(``PSYCHOTACT_BIDS_VALIDATOR_CACHE`` overrides where). The first run downloads it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from psychotact.analysis.synthetic import generate_study
from psychotact.cli import main

VERSION = "1.15.0"


def _validator() -> Path:
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        # CI's machines have Node.js: there, a missing node is a broken set-up, not a skip.
        if os.environ.get("CI"):
            pytest.fail("CI has no node/npm: the BIDS validator must run on CI")
        pytest.skip("Node.js (node and npm) is not installed, so the BIDS validator cannot run")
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


def test_official_validator_accepts_the_export(tmp_path: Path) -> None:
    exe = _validator()
    root = tmp_path / "data"
    generate_study(root, 3, seed=5)
    (root / "sub-S001" / "subject.toml").write_text(
        'schema_version = 1\nid = "S001"\nage = 40\nhandedness = "R"\n', encoding="utf-8"
    )
    cal = root / "sub-S002" / "calibration"
    cal.mkdir()
    (cal / "20261214T090000Z.toml").write_text(
        "schema_version = 1\n[device]\nlimit_ma = 8.0\n", encoding="utf-8"
    )
    out = tmp_path / "bids"
    assert main(["export", "bids", str(root), "--out", str(out), "--author", "Lab"]) == 0
    done = subprocess.run(
        [str(exe), str(out), "--json"], capture_output=True, text=True, timeout=600, check=False
    )
    report = json.loads(done.stdout)
    errors = [(e["key"], e.get("reason")) for e in report["issues"]["errors"]]
    assert errors == []
    assert done.returncode == 0
    assert (out / "derivatives" / "psychotact-calibration" / "sub-S002").is_dir()
    assert report["summary"]["subjects"] == ["S001", "S002", "S003"]
    assert sorted(report["summary"]["tasks"]) == ["FD", "HD", "PD", "SiD", "SpD"]
