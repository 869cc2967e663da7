"""The marker objects, the clock pair and the stream descriptions (pure: no pylsl)."""

from __future__ import annotations

import math

import pytest

from psychotact.lsl.markers import ClockPair, Event, decode, encode, marker
from psychotact.lsl.streams import eskin_spec, markers_spec, source_id, stim_spec
from psychotact.model.protocol import PhaseId
from psychotact.session.lsl import amplitudes
from psychotact.stim.acks import Acknowledged
from psychotact.stim.commands import PadDrive


def test_a_marker_is_one_json_object_with_the_fields_every_reader_needs() -> None:
    m = marker(
        Event.RESPONSE,
        task="FD",
        phase=PhaseId.VALIDATION,
        trial=3,
        t=12.3456789,
        stimulus="index",
        response="middle",
        correct=False,
        pads=frozenset({5, 2}),
    )
    text = encode(m)
    assert "\n" not in text
    back = decode(text)
    assert back == {
        "event": "response",
        "task": "FD",
        "phase": "validation",
        "trial": 3,
        "session_time": 12.345679,
        "stimulus": "index",
        "response": "middle",
        "correct": False,
        "pads": [2, 5],
    }


def test_decode_refuses_what_is_no_marker() -> None:
    with pytest.raises(ValueError):
        decode('["event"]')


def test_the_clock_pair_maps_both_ways() -> None:
    pair = ClockPair(session=10.0, lsl=5000.25)
    assert pair.to_lsl(12.5) == pytest.approx(5002.75)
    assert pair.to_session(pair.to_lsl(3.0)) == pytest.approx(3.0)


def test_a_stimulation_sample_is_the_acknowledged_amplitude_per_channel() -> None:
    on = Acknowledged(1.0, {3: PadDrive(2.5, 100), 64: PadDrive(1.0, 200)}, 7)
    sample = amplitudes(on)
    assert len(sample) == 64 and sample[2] == 2.5 and sample[63] == 1.0
    assert sum(sample) == 3.5
    lost = amplitudes(Acknowledged(2.0, {3: PadDrive(2.5, 100)}, 7, known=False))
    assert lost[2] == 2.5 and math.isnan(lost[0])  # the rest is not known


def test_the_streams_are_described() -> None:
    assert markers_spec().channel_format == "string" and markers_spec().channel_count == 1
    eskin = eskin_spec()
    assert (eskin.rate_hz, eskin.channel_count, eskin.channel_format) == (2000.0, 64, "float32")
    assert {c.unit for c in eskin.channels} == {"V"}
    assert len({c.label for c in eskin.channels}) == 64
    stim = stim_spec(anodes=[47, 48])
    assert stim.rate_hz == 0.0 and stim.channel_count == 64
    assert [c.label for c in stim.channels if c.type == "Anode"] == ["CH47_anode", "CH48_anode"]
    assert "sub-S1" in source_id("S1", "02", "FD", "markers")
    assert "ses-02" in source_id("S1", "02", "FD", "markers")
