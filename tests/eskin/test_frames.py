"""The frame parser: round trip, chunking, garbage, corruption, drops; never raises."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.eskin.frames import DEFAULT_PROFILE, FrameParser, FrameProfile, encode_frames

FRAME = DEFAULT_PROFILE.frame_bytes


def _frames(n: int, first_seq: int = 0, seed: int = 0) -> tuple[np.ndarray, bytes]:
    counts = np.random.default_rng(seed).integers(-32768, 32767, (n, 64), dtype=np.int16)
    return counts, encode_frames(DEFAULT_PROFILE, first_seq, counts)


def test_default_profile_is_documented_size() -> None:
    assert FRAME == 2 + 2 + 128 + 2


def test_round_trip_in_one_chunk() -> None:
    counts, data = _frames(50, first_seq=65530)
    p = FrameParser()
    out = p.feed(data)
    assert np.array_equal(out.counts, counts)
    assert out.seq.tolist() == [(65530 + i) % 65536 for i in range(50)]
    assert p.stats.dropped == 0 and p.stats.corrupt == 0 and p.stats.skipped_bytes == 0


@settings(max_examples=40, deadline=None)
@given(cuts=st.lists(st.integers(0, 20 * FRAME), max_size=30))
def test_any_chunking_gives_the_same_frames(cuts: list[int]) -> None:
    counts, data = _frames(20)
    p = FrameParser()
    got = []
    edges = sorted({0, len(data), *(c for c in cuts if c <= len(data))})
    for a, b in itertools.pairwise(edges):
        got.append(p.feed(data[a:b]).counts)
    assert np.array_equal(np.concatenate(got), counts)


@settings(max_examples=60, deadline=None)
@given(garbage=st.binary(max_size=3 * FRAME), chunk=st.integers(1, 400))
def test_resyncs_within_one_frame_after_garbage(garbage: bytes, chunk: int) -> None:
    counts, clean = _frames(5, seed=1)
    data = garbage + clean
    p = FrameParser()
    got = [p.feed(data[k : k + chunk]).counts for k in range(0, len(data), chunk)]
    out = np.concatenate(got)
    # every clean frame is recovered: resync costs no clean frame at all
    assert len(out) >= 5
    assert np.array_equal(out[-5:], counts)


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=2000))
def test_random_bytes_never_raise(data: bytes) -> None:
    p = FrameParser()
    p.feed(data)
    p.feed(data[::-1])


@settings(max_examples=60, deadline=None)
@given(
    # up to 3 bit errors: CRC-16/XMODEM (Hamming distance 4 here) is certain to catch them
    flips=st.lists(
        st.tuples(st.integers(0, 10 * FRAME - 1), st.sampled_from([1 << b for b in range(8)])),
        min_size=1,
        max_size=3,
    ),
)
def test_corrupt_frames_are_refused_and_counted(flips: list[tuple[int, int]]) -> None:
    counts, data = _frames(10, seed=2)
    broken = bytearray(data)
    for pos, x in flips:
        broken[pos] ^= x
    hit_frames = {
        i
        for i in range(10)
        if broken[i * FRAME : (i + 1) * FRAME] != data[i * FRAME : (i + 1) * FRAME]
    }
    p = FrameParser()
    out = p.feed(bytes(broken) + _frames(3, first_seq=10, seed=3)[1])
    good = [i for i in range(10) if i not in hit_frames]
    # every untouched frame is still there, in order, and the damaged ones are not
    assert np.array_equal(out.counts[: len(good)], counts[good])
    assert len(out.counts) == len(good) + 3
    # losses before the first good frame cannot be known from the counter
    assert p.stats.dropped == len([i for i in hit_frames if i > good[0]]) if good else True


def test_truncated_frame_then_stream_continues() -> None:
    counts, data = _frames(6, seed=4)
    p = FrameParser()
    out1 = p.feed(data[: 2 * FRAME + 50])  # frame 3 cut short, never completed
    out2 = p.feed(data[3 * FRAME :])
    assert np.array_equal(np.concatenate([out1.counts, out2.counts]), counts[[0, 1, 3, 4, 5]])
    assert p.stats.dropped == 1


@settings(max_examples=60, deadline=None)
@given(shift=st.integers(1, FRAME - 1), chunk=st.integers(1, 3 * FRAME))
def test_shifted_stream(shift: int, chunk: int) -> None:
    counts, data = _frames(8, seed=5)
    p = FrameParser()
    tail = data[shift:]
    out = np.concatenate([p.feed(tail[k : k + chunk]).counts for k in range(0, len(tail), chunk)])
    # the cut frame is lost, the next one is already whole: resync within one frame
    assert np.array_equal(out, counts[1:])
    assert p.stats.skipped_bytes >= FRAME - shift


def test_drops_counted_across_wrap() -> None:
    p = FrameParser()
    _, a = _frames(3, first_seq=65533)
    _, b = _frames(3, first_seq=2)  # 0 and 1 missing
    p.feed(a + b)
    assert p.stats.dropped == 2


def test_other_profiles() -> None:
    prof = FrameProfile(
        sync="FFAA55", channels=8, byte_order="big", sequence_bytes=1, checksum="sum8"
    )
    counts = np.arange(32, dtype=np.int16).reshape(4, 8) - 10
    p = FrameParser(prof)
    out = p.feed(b"\x00\x01" + encode_frames(prof, 250, counts))
    assert np.array_equal(out.counts, counts)
    assert prof.frame_bytes == 3 + 1 + 16 + 1


def test_bad_profile_sync() -> None:
    with pytest.raises(ValueError, match="hex"):
        FrameProfile(sync="zz")


def test_profile_from_a_toml_file(tmp_path) -> None:
    from psychotact.errors import InputError
    from psychotact.eskin.pipeline import profile_named

    path = tmp_path / "board.toml"
    path.write_text('name = "board"\nsync = "AA55"\nchannels = 32\nchecksum = "none"\n')
    prof = profile_named(str(path))
    assert prof.channels == 32 and prof.frame_bytes == 2 + 2 + 64
    path.write_text('sync = "AA55"\nchanels = 32\n')
    with pytest.raises(InputError, match="chanels"):
        profile_named(str(path))
    with pytest.raises(InputError, match="unknown e-skin profile"):
        profile_named("nope")
