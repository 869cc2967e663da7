"""Golden tests: every command and every reply, byte for byte."""

from __future__ import annotations

import locale
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psychotact.errors import InputError
from psychotact.stim.commands import (
    Encoder,
    Expect,
    PadDrive,
    ReplyKind,
    battery_percent,
    parse_line,
    word_after,
)
from psychotact.stim.numbers import format_amp, quantise_width
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.safety import CapExceeded, Caps

from .conftest import tweak


@pytest.fixture
def enc(profile: DeviceProfile) -> Encoder:
    return Encoder(profile, Caps(global_cap_ma=6.0, pad_caps_ma={5: 2.0}))


def test_start_up_and_query_commands(enc: Encoder) -> None:
    assert enc.frame(enc.identify()) == b"iam TACTILITY\r\n"
    assert enc.identify().expect == Expect.CONNECTION
    assert enc.frame(enc.declare_pads()) == b"elec 1 *pads_qty 64\r\n"
    assert enc.frame(enc.battery()) == b"battery ?\r\n"
    assert enc.frame(enc.hardware()) == b"hardware ?\r\n"
    assert enc.frame(enc.firmware()) == b"firmware ?\r\n"
    assert enc.battery().expect == Expect.BATTERY
    assert enc.frame(enc.frequency(30)) == b"freq 30\r\n"
    assert enc.frame(enc.stim_on()) == b"stim on\r\n"
    assert enc.frame(enc.stim_off()) == b"stim off\r\n"
    assert enc.frame(enc.deselect(10)) == b"velec 10 *selected 0\r\n"
    assert enc.frame(enc.reselect(10)) == b"velec 10 *selected 1\r\n"


def test_message_ids_and_line_ending(profile: DeviceProfile) -> None:
    lf = Encoder(tweak(profile, "link", line_ending="\n"), Caps(6.0))
    assert lf.frame(lf.stim_off(), msg_id=7) == b"[7] stim off\n"


def test_default_sparse_definition_lists_the_anode_pads(enc: Encoder) -> None:
    """The study's set-up: two anode channels, named in every definition."""
    drives = {5: PadDrive(2.0, 100), 3: PadDrive(2.5, 250)}
    assert enc.velec(10, drives, selected=True, anodes=[47, 48]).line == (
        "velec 10 *name p10 *elec 1 *pads 3=C,5=C,47=A,48=A"
        " *amp 3=2.5,5=2.0 *width 3=250,5=100 *selected 1 *sync 0"
    )


def test_sparse_definition_with_special_anodes(profile: DeviceProfile) -> None:
    enc = Encoder(tweak(profile, "encoding", special_anodes=True), Caps(6.0))
    drives = {5: PadDrive(2.0, 100), 3: PadDrive(2.5, 250)}
    assert enc.velec(10, drives, selected=True).line == (
        "velec 10 *special_anodes 1 *name p10 *elec 1 *pads 3=C,5=C"
        " *amp 3=2.5,5=2.0 *width 3=250,5=100 *selected 1 *sync 0"
    )


def test_sparse_definition_listing_anodes(profile: DeviceProfile) -> None:
    p = tweak(profile, "encoding", special_anodes=False, send_sync=False, trailing_comma=True)
    enc = Encoder(p, Caps(6.0))
    cmd = enc.velec(11, {3: PadDrive(1.0, 100)}, selected=False, anodes=[17, 33])
    assert cmd.line == (
        "velec 11 *name p11 *elec 1 *pads 3=C,17=A,33=A, *amp 3=1.0, *width 3=100, *selected 0"
    )


def test_full_definition_lists_every_pad_and_an_anode_mask(profile: DeviceProfile) -> None:
    p = tweak(profile.model_copy(update={"pad_count": 4}), "encoding", pad_syntax="full")
    enc = Encoder(p, Caps(6.0))
    cmd = enc.velec(10, {2: PadDrive(2.5, 200), 3: PadDrive(0.0, 100)}, selected=True, anodes=[4])
    assert cmd.line == (
        "velec 10 *name p10 *elec 1 *cathodes 1=0,2=1,3=0,4=0 *anode 8"
        " *amp 1=0.0,2=2.5,3=0.0,4=0.0 *width 1=100,2=200,3=100,4=100 *selected 1 *sync 0"
    )


def test_anode_mask_covers_64_pads(profile: DeviceProfile) -> None:
    enc = Encoder(tweak(profile, "encoding", pad_syntax="full"), Caps(6.0))
    line = enc.velec(10, {}, selected=False, anodes=[64]).line
    assert f"*anode {2**63}" in line


@pytest.mark.parametrize(
    ("pad", "amp", "why"),
    [
        (1, 10.5, "global cap of 6 mA"),  # the stricter limit is named
        (1, 6.05, "global cap of 6 mA"),
        (5, 2.1, "pad 5 cap of 2 mA"),
        (1, -0.1, "negative"),
        (1, math.nan, "not an amplitude"),
        (1, math.inf, "not an amplitude"),
    ],
)
def test_refuses_amplitudes_out_of_range(enc: Encoder, pad: int, amp: float, why: str) -> None:
    with pytest.raises(CapExceeded, match=why):
        enc.velec(10, {pad: PadDrive(amp, 100)}, selected=True)


def test_caps_never_exceed_the_device_limit(profile: DeviceProfile) -> None:
    enc = Encoder(profile, Caps(global_cap_ma=50.0))
    with pytest.raises(CapExceeded, match="device limit"):
        enc.velec(10, {1: PadDrive(10.1, 100)}, selected=True)
    assert "1=10.0" in enc.velec(10, {1: PadDrive(10.0, 100)}, selected=True).line


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda e: e.velec(10, {65: PadDrive(1.0, 100)}, selected=True), "no pad 65"),
        (lambda e: e.velec(10, {0: PadDrive(1.0, 100)}, selected=True), "no pad 0"),
        (lambda e: e.velec(10, {1: PadDrive(1.0, 40)}, selected=True), "pulse width 40"),
        (lambda e: e.velec(10, {1: PadDrive(1.0, 5010)}, selected=True), "pulse width 5010"),
        (lambda e: e.frequency(0), "frequency 0"),
        (lambda e: e.frequency(401), "frequency 401"),
    ],
)
def test_refuses_bad_values(enc: Encoder, make, match: str) -> None:
    with pytest.raises(InputError, match=match):
        make(enc)


def test_numbers_are_quantised_down_to_the_grid(profile: DeviceProfile) -> None:
    lim = profile.limits
    assert [format_amp(a, lim) for a in (2.56, 9.99, 0.1 + 0.2, 3, 0.04, 10)] == [
        "2.5",
        "9.9",
        "0.3",
        "3.0",
        "0.0",
        "10.0",
    ]
    assert [quantise_width(w, lim) for w in (105, 50, 5000, 49)] == [100, 50, 5000, 50]


def test_decimal_point_ignores_the_locale(monkeypatch: pytest.MonkeyPatch, enc: Encoder) -> None:
    # No de_DE locale may be installed; try it, and also make every locale-aware
    # formatter say ',' so any code that consults the locale would show it.
    before = locale.setlocale(locale.LC_ALL)
    for name in ("de_DE.UTF-8", "de_DE.utf8", "fr_FR.UTF-8"):
        try:
            locale.setlocale(locale.LC_ALL, name)
            break
        except locale.Error:
            continue
    try:
        conv = dict(locale.localeconv())
        conv.update(decimal_point=",", thousands_sep=".")
        monkeypatch.setattr(locale, "localeconv", lambda: conv)
        assert locale.str(2.5) == "2,5"  # the patch is effective for locale-aware code
        line = enc.velec(10, {1: PadDrive(2.5, 100)}, selected=True).line
        assert "1=2.5" in line and "," not in line.split("*amp ")[1].split(" ")[0].replace("1=", "")
        assert enc.frame(enc.frequency(30)) == b"freq 30\r\n"
    finally:
        locale.setlocale(locale.LC_ALL, before)


@given(
    amps=st.dictionaries(st.integers(1, 64), st.floats(-1, 12) | st.just(math.nan), max_size=8),
    cap=st.floats(0, 12),
    pad_caps=st.dictionaries(st.integers(1, 64), st.floats(0, 12), max_size=8),
)
def test_no_encoded_amplitude_exceeds_a_limit(amps, cap, pad_caps) -> None:
    from psychotact.stim.profile_files import load_profile

    profile = load_profile("tactility64")
    caps = Caps(global_cap_ma=cap, pad_caps_ma=pad_caps)
    enc = Encoder(profile, caps)
    try:
        line = enc.velec(10, {p: PadDrive(a, 100) for p, a in amps.items()}, selected=True).line
    except CapExceeded:
        return
    listed = line.split("*amp ")[1].split(" ")[0]
    for item in filter(None, listed.split(",")):
        pad, value = item.split("=")
        assert float(value) <= min(10.0, cap, pad_caps.get(int(pad), 99.0)) + 1e-9
        assert "." in value and value.count(".") == 1


GOLDEN_REPLIES = [
    ("Re:[] ok", ReplyKind.OK, None),
    ("Re:[] ok\r\n", ReplyKind.OK, None),
    ("Re:[42] ok", ReplyKind.OK, 42),
    ("Re:[] new connection", ReplyKind.CONNECTION, None),
    ("Re:[] re-connection", ReplyKind.CONNECTION, None),
    ("Re:[] battery *capacity=87% *voltage=3.92V *current=0.0mA", ReplyKind.BATTERY, None),
    ("Re:[] hardware TACTILITY-64 rev B", ReplyKind.HARDWARE, None),
    ("Re:[] firmware 2.1.0", ReplyKind.FIRMWARE, None),
    ("hardware TACTILITY-64", ReplyKind.HARDWARE, None),
    ("Re:[] error amplitude above 10.0 mA on pad 3", ReplyKind.ERROR, None),
    ("Re:[] something new", ReplyKind.OTHER, None),
    ("heartbeat", ReplyKind.MESSAGE, None),
    ("battery low *capacity=15%", ReplyKind.MESSAGE, None),
    ("\x00\xff garbage", ReplyKind.MESSAGE, None),
    ("", ReplyKind.MESSAGE, None),
]


@pytest.mark.parametrize(("line", "kind", "msg_id"), GOLDEN_REPLIES)
def test_replies_parse(
    profile: DeviceProfile, line: str, kind: ReplyKind, msg_id: int | None
) -> None:
    reply = parse_line(line, profile)
    assert (reply.kind, reply.msg_id) == (kind, msg_id)
    assert reply.text == line.strip("\r\n")


def test_reply_fields(profile: DeviceProfile) -> None:
    battery = parse_line("Re:[] battery *capacity=87% *voltage=3.92V", profile)
    assert battery_percent(battery) == 87
    assert battery.fields["voltage"] == "3.92V"
    assert battery_percent(parse_line("Re:[] battery *capacity=??", profile)) is None
    hw = parse_line("Re:[] hardware TACTILITY-64 rev B", profile)
    assert word_after(hw, "hardware") == "TACTILITY-64 rev B"


@given(st.text(max_size=80))
def test_parsing_never_raises(line: str) -> None:
    from psychotact.stim.profile_files import load_profile

    parse_line(line, load_profile("tactility64"))
