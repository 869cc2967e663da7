"""Calibration files: round trip, never overwritten, the newest is current."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import pytest

from psychotact.calibration.limits import Response
from psychotact.calibration.presets import PRESETS
from psychotact.calibration.procedure import Procedure, ProcedurePlan
from psychotact.calibration.store import (
    list_calibrations,
    load,
    load_current,
    save_new,
)
from psychotact.errors import InputError

NOON = datetime(2026, 12, 14, 12, 0, 0, tzinfo=UTC)


def calibration(subject: str = "t1"):
    plan = ProcedurePlan(
        subject=subject,
        preset="classic",
        order="electrode",
        pads=(1, 2),
        limits=PRESETS["classic"],
        caps_ma={1: 6.0, 2: 1.0},
        global_cap_ma=6.0,
        device_url="sim://",
        device_limit_ma=9.0,
    )
    proc = Procedure(plan)
    while proc.run.current_pad == 1:
        p = proc.run.next_presentation()
        proc.respond(Response.FELT if p.amplitude_ma >= 1.0 else Response.NOT_FELT)  # type: ignore[union-attr]
    while proc.run.current_pad == 2:
        proc.respond(Response.NOT_FELT)  # never felt at its 1.0 mA cap
    return proc.calibration(created="2026-12-14T12:00:00Z", identity="sim box")


def test_round_trip_keeps_everything(tmp_path: Path) -> None:
    cal = calibration()
    path = save_new(tmp_path, cal, now=NOON)
    assert path == tmp_path / "calibration" / "20261214T120000Z.toml"
    back = load(path)
    assert back.path == path
    assert back.model_dump() == cal.model_dump()
    assert back.pad(2).status == "not_felt_at_cap" and back.pad(2).threshold_ma is None
    assert 2 not in back.working_ma() and back.caps_ma()[2] == 1.0
    assert len(back.presentations) == len(cal.presentations) > 0
    text = path.read_text()
    assert "\npads = [\n    { pad = 1," in text  # one row per pad, readable


def test_never_overwritten_and_newest_is_current(tmp_path: Path) -> None:
    first = save_new(tmp_path, calibration(), now=NOON)
    before = first.read_bytes()
    second = save_new(tmp_path, calibration(), now=NOON)  # same second
    third = save_new(tmp_path, calibration(), now=NOON)
    assert second.name == "20261214T120000Z-2.toml" and third.name == "20261214T120000Z-3.toml"
    assert first.read_bytes() == before
    assert list_calibrations(tmp_path) == [first, second, third]
    assert load_current(tmp_path).path == third  # type: ignore[union-attr]
    # A clock set back still makes a newer file, not an older-looking one.
    earlier = save_new(tmp_path, calibration(), now=datetime(2020, 1, 1, tzinfo=UTC))
    assert list_calibrations(tmp_path)[-1] == earlier


def test_no_calibration_yet(tmp_path: Path) -> None:
    assert load_current(tmp_path) is None
    assert list_calibrations(tmp_path) == []


def test_a_broken_file_names_itself(tmp_path: Path) -> None:
    path = save_new(tmp_path, calibration(), now=NOON)
    path.write_text(path.read_text().replace("cap_ma = 6.0", "cap_ma = 60.0"))
    with pytest.raises(InputError, match=path.name):
        load_current(tmp_path)
