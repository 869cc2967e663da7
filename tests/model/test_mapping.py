from hypothesis import given
from hypothesis import strategies as st

from psychotact.model.default_mapping import ANODE_CHANNELS, UNCONNECTED_PADS, default_mapping
from psychotact.model.forearm import AnodeElectrode, Forearm, Role
from psychotact.model.hand import Region, region_sensors
from psychotact.model.history import History
from psychotact.model.mapping import Level, Mapping

sensor_ids = st.integers(min_value=1, max_value=64)
pad_ids = st.integers(min_value=1, max_value=64)


def test_default_mapping_follows_the_thesis_layout() -> None:
    m = default_mapping()
    assert len(m.forearm.cathodes) == 62
    # the anodes are two separate electrodes on channels of their own, not matrix pads;
    # the two matrix positions of those channel numbers are unconnected
    assert m.forearm.anodes == ANODE_CHANNELS == (47, 48)
    assert [a.name for a in m.forearm.anode_electrodes] == ["A1", "A2"]
    assert m.forearm.unconnected == UNCONNECTED_PADS == (47, 48)
    assert len(m.forearm.cathodes) + len(m.forearm.anodes) == 64
    assert m.errors() == []
    # index on V1's left columns, middle on its right, fingertip on the top row
    assert [m.pads_of(s)[0] for s in region_sensors(Region.INDEX)[:2]] == [1, 2]
    assert [m.pads_of(s)[0] for s in region_sensors(Region.MIDDLE)[:2]] == [3, 4]
    assert [m.pads_of(s)[0] for s in region_sensors(Region.RING)[:2]] == [17, 18]
    assert [m.pads_of(s)[0] for s in region_sensors(Region.LITTLE)[:2]] == [19, 20]
    # the last fingertip row is the matrix's bottom row (proximal)
    assert m.pads_of(region_sensors(Region.INDEX)[-1]) == (13 + 1,)
    # thumb and palm on the dorsal matrices
    assert {m.forearm.pad(m.pads_of(s)[0]).electrode for s in region_sensors(Region.THUMB)} == {
        "D1"
    }
    assert {m.forearm.pad(m.pads_of(s)[0]).electrode for s in region_sensors(Region.PALM)} == {"D2"}
    # 64 sensors on 62 cathodes: exactly two pads are shared, and reported
    assert len(m.shared_pads) == 2
    assert [w.field for w in m.warnings()] == ["pads.62", "pads.63"]


def test_driving_the_position_of_an_anode_channel_is_an_error() -> None:
    m = default_mapping().assign(1, ANODE_CHANNELS[0])
    errors = m.errors()
    assert len(errors) == 1
    assert errors[0].field == "sensors.1"
    assert "unconnected" in errors[0].message and "anode A1" in errors[0].message


def test_driving_an_unconnected_pad_is_an_error() -> None:
    m = default_mapping().set_role(33, Role.UNCONNECTED)
    assert any("unconnected" in e.message for e in m.errors())


def test_an_anode_on_a_cathode_channel_is_an_error() -> None:
    fa = default_mapping().forearm
    clashing = fa.model_copy(
        update={"anode_electrodes": (*fa.anode_electrodes, AnodeElectrode(name="A3", channel=5))}
    )
    m = default_mapping().model_copy(update={"forearm": clashing})
    assert any("channel 5 goes to pad 5 and anode A3" in e.message for e in m.errors())


def test_a_pad_on_a_channel_of_another_number_is_an_error() -> None:
    """The driver addresses channels by pad id: a rewired pad would stimulate elsewhere."""
    m = Mapping(forearm=Forearm.build(anodes=[47, 48], channels={5: 60}), sensors={1: (5,)})
    assert any(e.field == "forearm.channels.5" for e in m.errors())


def test_set_anode_and_back() -> None:
    m = default_mapping().clear(1).set_anode(33)
    assert m.forearm.anodes == (33, 47, 48)
    assert m.forearm.anode_on(33).name == "A3"
    assert m.forearm.pad(33).role == Role.UNCONNECTED
    back = m.set_role(33, Role.CATHODE)
    assert back.forearm.anodes == (47, 48) and back.forearm.pad(33).role == Role.CATHODE


def test_two_pads_on_one_channel_is_an_error() -> None:
    m = Mapping(forearm=Forearm.build(anodes=[48], channels={2: 1}), sensors={1: (1,)})
    assert any("channel 1" in e.message for e in m.errors())


def test_channel_out_of_range_is_an_error() -> None:
    m = Mapping(forearm=Forearm.build(anodes=[48], channels={2: 65}), sensors={})
    assert any(e.field == "forearm.channels.2" for e in m.errors())


def test_unknown_sensor_and_pad_are_errors() -> None:
    m = Mapping(forearm=Forearm.build(anodes=[48]), sensors={70: (1,), 2: (99,)})
    fields = {e.field for e in m.errors()}
    assert fields == {"sensors.70", "sensors.2"}


def test_unmapped_sensor_is_a_warning() -> None:
    m = default_mapping().clear(5)
    assert m.unmapped == (5,)
    assert any(w.field == "sensors" and "5 (thumb)" in w.message for w in m.warnings())


def test_no_anode_is_a_warning() -> None:
    """(and an empty forearm has no anode electrodes at all)"""
    m = Mapping(forearm=Forearm.build(), sensors={1: (1,)})
    assert any(w.field == "forearm.anodes" for w in m.warnings())


def test_swap_exchanges_pads() -> None:
    m = default_mapping()
    s = m.swap(15, 23)
    assert s.pads_of(15) == m.pads_of(23)
    assert s.pads_of(23) == m.pads_of(15)


def test_pads_for_contacts() -> None:
    m = default_mapping()
    assert m.pads_for({60, 63}) == frozenset({62})


@given(
    st.lists(
        st.tuples(st.sampled_from(["assign", "add", "clear", "swap", "role"]), sensor_ids, pad_ids),
        max_size=30,
    )
)
def test_edits_never_break_validation(edits: list[tuple[str, int, int]]) -> None:
    """Any edit sequence leaves a mapping that validates without raising, and
    every error names a field; a pad that is not a cathode is never silently driven."""
    m = default_mapping()
    for op, s, p in edits:
        if op == "assign":
            m = m.assign(s, p)
        elif op == "add":
            m = m.add_pad(s, p)
        elif op == "clear":
            m = m.clear(s)
        elif op == "swap":
            m = m.swap(s, (p % 64) + 1)
        else:
            m = m.set_anode(p) if s % 2 else m.set_role(p, Role.CATHODE)
    issues = m.issues()
    assert all(i.field for i in issues)
    flagged = {i.field for i in issues if i.level == Level.ERROR}
    for sid, pads in m.sensors.items():
        if any(m.forearm.pad(p).role != Role.CATHODE for p in pads):
            assert f"sensors.{sid}" in flagged
    # an anode channel is never also a cathode pad's channel
    assert not set(m.forearm.anodes) & set(m.forearm.cathodes)


def test_history_undo_redo_and_dirty() -> None:
    h = History(1)
    assert not h.dirty
    h.do(2)
    h.do(3)
    assert h.dirty and h.current == 3
    assert h.undo() and h.current == 2
    assert h.redo() and h.current == 3
    assert not h.redo()
    h.mark_saved()
    assert not h.dirty
    h.undo()
    h.do(5)
    assert not h.redo()  # a new value drops what was undone
