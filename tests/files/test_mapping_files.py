import os
import signal
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psychotact.errors import InputError
from psychotact.files.atomic import write_atomic
from psychotact.files.mappings import (
    SCHEMA_VERSION,
    load_mapping,
    mapping_to_data,
    read_mapping,
    save_mapping,
)
from psychotact.model.default_mapping import default_mapping
from psychotact.model.forearm import Role


def test_round_trip_is_identity(tmp_path: Path) -> None:
    m = default_mapping().clear(3).add_pad(15, 5).set_role(10, Role.UNCONNECTED).set_anode(33)
    path = tmp_path / "m.toml"
    save_mapping(path, m)
    assert load_mapping(path, strict=False) == m
    save_mapping(path, load_mapping(path, strict=False))
    assert load_mapping(path, strict=False) == m


@given(
    st.dictionaries(
        st.integers(1, 64),
        st.lists(st.integers(1, 64), min_size=1, max_size=3, unique=True),
        max_size=64,
    ),
    st.lists(st.integers(1, 64), max_size=3, unique=True),
)
@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_round_trip_property(
    tmp_path: Path, sensors: dict[int, list[int]], anodes: list[int]
) -> None:
    base = default_mapping()
    m = base.model_copy(update={"sensors": {s: tuple(p) for s, p in sorted(sensors.items())}})
    for a in anodes:
        m = m.set_anode(a)
    path = tmp_path / "prop.toml"
    save_mapping(path, m)
    assert load_mapping(path, strict=False) == m


def test_save_keeps_the_previous_version_as_backup(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    save_mapping(path, default_mapping())
    first = path.read_text()
    save_mapping(path, default_mapping().clear(1))
    assert (tmp_path / "m.toml.bak").read_text() == first
    assert load_mapping(path, strict=False).unmapped == (1,)


def test_atomic_write_leaves_the_old_file_when_the_write_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "x.txt"
    write_atomic(path, "old")

    def boom(*_a: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        write_atomic(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


@pytest.mark.parametrize("fault", ["EIO", "SIGTERM"])
def test_a_save_with_backup_cut_short_between_its_renames_keeps_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fault: str
) -> None:
    """The old file went to .bak by one rename and the new one took its place by a second:
    a failure or a stop signal between the two (the handler raises at any bytecode) left
    no mapping.toml at all, so the subject had "no mapping file"."""
    import errno

    from psychotact.signals import Interrupted

    path = tmp_path / "mapping.toml"
    save_mapping(path, default_mapping())
    old = path.read_text()
    original = os.replace

    def replace(src: object, dst: object) -> None:
        if Path(str(dst)) == path:  # the new file taking the old one's place
            if fault == "EIO":
                raise OSError(errno.EIO, os.strerror(errno.EIO))
            raise Interrupted(signal.SIGTERM)
        original(src, dst)  # type: ignore[arg-type]

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises((OSError, Interrupted)):
        save_mapping(path, default_mapping().clear(1))
    monkeypatch.setattr(os, "replace", original)
    assert path.read_text() == old  # the old file, whole, where it was
    assert {p.name for p in tmp_path.iterdir()} <= {"mapping.toml", "mapping.toml.bak"}


def test_strict_load_refuses_a_mapping_with_errors(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    save_mapping(path, default_mapping().assign(1, 47))
    with pytest.raises(InputError) as e:
        load_mapping(path)
    assert str(path) in str(e.value) and "sensors.1" in str(e.value)
    assert load_mapping(path, strict=False).pads_of(1) == (47,)


def _valid_data() -> dict:
    return mapping_to_data(default_mapping())


BREAKERS = {
    "wrong schema version": lambda d: d.update(schema_version=3),
    "no schema version": lambda d: d.pop("schema_version"),
    "pads as text": lambda d: d["sensors"].update({"3": "seven"}),
    "sensor key not a number": lambda d: d["sensors"].update({"abc": [1]}),
    "unknown sensor": lambda d: d["sensors"].update({"99": [1]}),
    "unknown pad": lambda d: d["sensors"].update({"3": [77]}),
    "anode as a pad number": lambda d: d["forearm"].update(anodes=[47, 48]),
    "anode without channel": lambda d: d["forearm"]["anodes"][0].pop("channel"),
    "anode on a cathode's channel": lambda d: d["forearm"]["anodes"][0].update(channel=5),
    "two anodes on one channel": lambda d: d["forearm"]["anodes"][1].update(channel=47),
    "anode off the device": lambda d: d["forearm"]["anodes"][0].update(channel=65),
    "position twice": lambda d: d["forearm"].update(unconnected=[47, 47]),
    "anode position reconnected": lambda d: d["forearm"].update(unconnected=[48]),
    "unknown top-level key": lambda d: d.update(colour="red"),
    "drives an anode": lambda d: d["sensors"].update({"3": [47]}),
    "channel clash": lambda d: d["forearm"].update(channels={"2": 1}),
}


@pytest.mark.parametrize("name", sorted(BREAKERS))
def test_broken_mapping_gives_one_line_naming_file_and_field(tmp_path: Path, name: str) -> None:
    data = _valid_data()
    BREAKERS[name](data)
    path = tmp_path / "broken.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(InputError) as e:
        load_mapping(path)
    message = str(e.value)
    assert "\n" not in message
    assert message.startswith(str(path) + ": ")


@given(st.data())
@settings(max_examples=80, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_truncated_or_garbled_mapping_never_crashes(tmp_path: Path, data: st.DataObject) -> None:
    text = tomli_w.dumps(_valid_data())
    cut = data.draw(st.integers(0, len(text)))
    junk = data.draw(st.text(max_size=5))
    path = tmp_path / "t.toml"
    path.write_text(text[:cut] + junk)
    try:
        tomllib.loads(text[:cut] + junk)
    except tomllib.TOMLDecodeError:
        parseable = False
    else:
        parseable = True
    try:
        m = load_mapping(path)
    except InputError as e:
        assert "\n" not in str(e)
        assert str(path) in str(e)
    else:
        assert parseable
        assert m.errors() == []


def test_atomic_write_keeps_or_sets_a_readable_mode(tmp_path: Path) -> None:
    path = tmp_path / "m.txt"
    write_atomic(path, "a")
    assert path.stat().st_mode & 0o777 == 0o644
    path.chmod(0o640)
    write_atomic(path, "b")
    assert path.stat().st_mode & 0o777 == 0o640


def test_the_file_keeps_anode_electrodes_apart_from_the_pads(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    save_mapping(path, default_mapping())
    data = tomllib.loads(path.read_text())
    assert data["schema_version"] == SCHEMA_VERSION == 2
    assert data["forearm"]["unconnected"] == [47, 48]
    assert [(a["name"], a["channel"]) for a in data["forearm"]["anodes"]] == [
        ("A1", 47),
        ("A2", 48),
    ]
    assert read_mapping(path) == (default_mapping(), None)


SCHEMA_1 = """schema_version = 1
name = "default"
description = "old"

[forearm]
anodes = [47, 48]
unused = [10]

[sensors]
1 = [33]
2 = 34
"""


def test_a_schema_1_file_loads_as_the_set_up_was_built_and_says_so(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text(SCHEMA_1)
    m, note = read_mapping(path)
    assert m.forearm.anodes == (47, 48)
    assert [a.name for a in m.forearm.anode_electrodes] == ["A1", "A2"]
    assert m.forearm.unconnected == (10, 47, 48)
    assert m.pads_of(1) == (33,) and m.pads_of(2) == (34,)
    assert note is not None and "\n" not in note
    assert note.startswith(f"{path}: schema 1 lists pad(s) 47, 48 as anodes")
    assert "A1 on channel 47" in note and "unconnected" in note
    # saved again, it is schema 2 and reads back the same, without a note
    save_mapping(path, m)
    assert read_mapping(path) == (m, None)


def test_the_demo_subject_and_an_old_default_agree(tmp_path: Path) -> None:
    """The default mapping as schema 1 wrote it reads as today's default."""
    old = tmp_path / "old_default.toml"
    data = mapping_to_data(default_mapping())
    data.update(schema_version=1)
    data["forearm"] = {"anodes": [47, 48], "unused": []}
    old.write_text(tomli_w.dumps(data))
    m, note = read_mapping(old)
    assert m == default_mapping() and note
    demo = Path(__file__).parents[2] / "subjects" / "sub-demo" / "mapping.toml"
    assert read_mapping(demo) == (default_mapping(), None)


def test_a_schema_1_file_driving_an_anode_pad_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text(SCHEMA_1.replace("1 = [33]", "1 = [47]"))
    with pytest.raises(InputError) as e:
        load_mapping(path)
    assert "sensors.1" in str(e.value) and "anode A1" in str(e.value)
