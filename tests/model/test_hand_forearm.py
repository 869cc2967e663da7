from collections import Counter

import pytest

from psychotact.model import forearm, hand
from psychotact.model.hand import Region


def test_sixty_four_sensors_in_the_thesis_regions() -> None:
    counts = Counter(s.region for s in hand.sensors())
    assert counts == {
        Region.THUMB: 14,
        Region.INDEX: 8,
        Region.MIDDLE: 8,
        Region.RING: 8,
        Region.LITTLE: 8,
        Region.PALM: 18,
    }
    assert [s.id for s in hand.sensors()] == list(range(1, 65))


def test_sensor_positions_are_unique_within_each_region() -> None:
    for region in Region:
        places = [(s.row, s.col) for s in hand.sensors() if s.region == region]
        assert len(set(places)) == len(places)


def test_the_six_regions_partition_the_sensors() -> None:
    groups = {region: hand.region_sensors(region) for region in hand.Region}
    assert len(groups) == 6
    every = sorted(s for ids in groups.values() for s in ids)
    assert every == list(range(1, 65))


def test_neighbours_are_symmetric() -> None:
    for a, ns in hand.REGION_NEIGHBOURS.items():
        assert a not in ns
        for b in ns:
            assert a in hand.REGION_NEIGHBOURS[b]


def test_unknown_sensor_is_a_clear_key_error() -> None:
    with pytest.raises(KeyError, match="sensors are 1-64"):
        hand.sensor(65)


def test_pad_numbering_round_trips() -> None:
    for pad_id in range(1, 65):
        name, row, col = forearm.pad_position(pad_id)
        assert forearm.pad_id_at(name, row, col) == pad_id
    assert forearm.pad_position(1) == ("V1", 0, 0)
    assert forearm.pad_position(64) == ("D2", 3, 3)


def test_forearm_has_two_volar_and_two_dorsal_electrodes() -> None:
    sides = Counter(e.side for e in forearm.ELECTRODES)
    assert sides == {forearm.Side.VOLAR: 2, forearm.Side.DORSAL: 2}


def test_forearm_build_sets_roles_and_channels() -> None:
    fa = forearm.Forearm.build(anodes=[47, 48], unused=[5], channels={5: 60})
    assert fa.anodes == (47, 48)
    assert [(a.name, a.channel) for a in fa.anode_electrodes] == [("A1", 47), ("A2", 48)]
    assert fa.unconnected == (5, 47, 48)
    assert fa.pad(5).role == forearm.Role.UNCONNECTED
    assert fa.channel_of(5) == 60
    assert len(fa.cathodes) == 61
