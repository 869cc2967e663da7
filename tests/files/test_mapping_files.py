import os
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from psychotact.errors import InputError
from psychotact.files.atomic import write_atomic
from psychotact.files.mappings import load_mapping, mapping_to_data, save_mapping
from psychotact.model.default_mapping import default_mapping
from psychotact.model.forearm import Role


def test_round_trip_is_identity(tmp_path: Path) -> None:
    m = default_mapping().clear(3).add_pad(15, 5).set_role(10, Role.UNUSED)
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
        m = m.set_role(a, Role.ANODE)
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
    "wrong schema version": lambda d: d.update(schema_version=2),
    "no schema version": lambda d: d.pop("schema_version"),
    "pads as text": lambda d: d["sensors"].update({"3": "seven"}),
    "sensor key not a number": lambda d: d["sensors"].update({"abc": [1]}),
    "unknown sensor": lambda d: d["sensors"].update({"99": [1]}),
    "unknown pad": lambda d: d["sensors"].update({"3": [77]}),
    "anode twice": lambda d: d["forearm"].update(anodes=[47, 47]),
    "anode and unused": lambda d: d["forearm"].update(unused=[47]),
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
