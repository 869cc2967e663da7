"""The stimulator's text protocol, pure: encode every command, parse every reply.

Every velec definition goes through :meth:`Encoder.velec`, which checks each
amplitude against the device limit and the caps it was given before a single
byte is produced: an out-of-range value raises, it is never clipped or sent.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum

from psychotact.errors import InputError
from psychotact.model.driver import PadDrive
from psychotact.stim.gate import check_line
from psychotact.stim.numbers import format_amp, quantise_width
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.safety import Caps, check_amp, check_frequency, check_pad, check_width


class Expect(StrEnum):
    """What reply a command waits for."""

    OK = "ok"
    CONNECTION = "connection"
    BATTERY = "battery"
    HARDWARE = "hardware"
    FIRMWARE = "firmware"


class ReplyKind(StrEnum):
    OK = "ok"
    CONNECTION = "connection"
    BATTERY = "battery"
    HARDWARE = "hardware"
    FIRMWARE = "firmware"
    ERROR = "error"
    OTHER = "other"  # a reply (Re:...) of no known form: still answers a command
    MESSAGE = "message"  # not a reply: heartbeat, low battery, anything unsolicited


@dataclass(frozen=True)
class Command:
    line: str  # without message id and line ending
    expect: Expect = Expect.OK


@dataclass(frozen=True)
class Reply:
    kind: ReplyKind
    text: str  # the line, CR/LF stripped
    msg_id: int | None = None
    body: str = ""  # after "Re:[..] "
    fields: Mapping[str, str] = field(default_factory=dict)

    @property
    def is_reply(self) -> bool:
        return self.kind != ReplyKind.MESSAGE

    def answers(self, expect: Expect) -> bool:
        return self.kind.value == expect.value


class Encoder:
    """Commands for one profile under one set of caps."""

    def __init__(self, profile: DeviceProfile, caps: Caps) -> None:
        self.profile = profile
        self.caps = caps

    # -- framing -----------------------------------------------------------------
    def frame(self, command: Command, msg_id: int | None = None) -> bytes:
        """The bytes for the wire. Every line passes the gate (:mod:`psychotact.stim.gate`)
        here, the one place lines become bytes: grammar, one line, amplitudes and caps."""
        check_line(command.line, self.profile, self.caps)
        prefix = f"[{msg_id:d}] " if msg_id is not None else ""
        return (prefix + command.line + self.profile.link.line_ending).encode("ascii")

    # -- start-up and queries ------------------------------------------------------
    def identify(self) -> Command:
        return Command(self.profile.handshake.identify, Expect.CONNECTION)

    def declare_pads(self) -> Command:
        template = self.profile.handshake.declare_pads
        try:
            return Command(template.format_map({"pads": self.profile.pad_count}))
        except (ValueError, KeyError, IndexError, AttributeError, TypeError) as e:
            raise InputError(
                f"{template[:40]!r} is not a template with {{pads}}: {e}",
                where="handshake.declare_pads",
            ) from None

    def battery(self) -> Command:
        return Command("battery ?", Expect.BATTERY)

    def hardware(self) -> Command:
        return Command("hardware ?", Expect.HARDWARE)

    def firmware(self) -> Command:
        return Command("firmware ?", Expect.FIRMWARE)

    def frequency(self, hz: int) -> Command:
        check_frequency(hz, self.profile.limits)
        return Command(f"freq {hz:d}")

    def stim_on(self) -> Command:
        return Command("stim on")

    def stim_off(self) -> Command:
        return Command("stim off")

    def deselect(self, velec_id: int) -> Command:
        return Command(f"velec {velec_id:d} *selected 0")

    def reselect(self, velec_id: int) -> Command:
        """Only for a profile whose box restarts a stored velec on this (reselect_restarts)."""
        return Command(f"velec {velec_id:d} *selected 1")

    # -- velec definitions -----------------------------------------------------------
    def velec_name(self, velec_id: int) -> str:
        return f"{self.profile.encoding.name_prefix}{velec_id:d}"

    def velec(
        self,
        velec_id: int,
        drives: Mapping[int, PadDrive],
        *,
        selected: bool,
        anodes: Iterable[int] = (),
    ) -> Command:
        """A whole velec definition: ``drives`` lists its cathodes (0 mA = listed but off)."""
        prof = self.profile
        anodes = sorted(set(anodes))
        for pad, drive in drives.items():
            check_pad(pad, prof.pad_count)
            check_amp(pad, drive.amp_ma, prof.limits, self.caps)
            check_width(drive.width_us, prof.limits)
        for pad in anodes:
            check_pad(pad, prof.pad_count)
            if pad in drives:
                raise ValueError(f"pad {pad} cannot be both cathode and anode")
        enc = prof.encoding
        head = f"velec {velec_id:d}"
        if enc.pad_syntax == "sparse":
            body = self._sparse(drives, anodes, head)
        else:
            body = self._full(drives, anodes, head)
        tail = f" *selected {int(selected)}" + (" *sync 0" if enc.send_sync else "")
        return Command(body + tail)

    def _list(self, items: Iterable[str]) -> str:
        text = ",".join(items)
        return text + "," if self.profile.encoding.trailing_comma and text else text

    def _amp(self, amp: float) -> str:
        return format_amp(amp, self.profile.limits)

    def _width(self, width: int) -> str:
        return str(quantise_width(width, self.profile.limits))

    def _sparse(self, drives: Mapping[int, PadDrive], anodes: list[int], head: str) -> str:
        enc = self.profile.encoding
        pads = sorted(drives)
        special = " *special_anodes 1" if enc.special_anodes else ""
        pad_items = [f"{p}=C" for p in pads] + (
            [] if enc.special_anodes else [f"{a}=A" for a in anodes]
        )
        return (
            f"{head}{special} *name {self.velec_name(int(head.split()[1]))} *elec {enc.elec}"
            f" *pads {self._list(pad_items)}"
            f" *amp {self._list(f'{p}={self._amp(drives[p].amp_ma)}' for p in pads)}"
            f" *width {self._list(f'{p}={self._width(drives[p].width_us)}' for p in pads)}"
        )

    def _full(self, drives: Mapping[int, PadDrive], anodes: list[int], head: str) -> str:
        prof = self.profile
        every = range(1, prof.pad_count + 1)
        mask = sum(1 << (a - 1) for a in anodes)
        default_width = prof.defaults.width_us
        cathodes = self._list(f"{p}={int(p in drives and drives[p].amp_ma > 0)}" for p in every)
        amps = self._list(
            f"{p}={self._amp(drives[p].amp_ma if p in drives else 0.0)}" for p in every
        )
        widths = self._list(
            f"{p}={self._width(drives[p].width_us if p in drives else default_width)}"
            for p in every
        )
        name = self.velec_name(int(head.split()[1]))
        return (
            f"{head} *name {name} *elec {prof.encoding.elec} *cathodes {cathodes}"
            f" *anode {mask:d} *amp {amps} *width {widths}"
        )


_REPLY = re.compile(r"^\[(\d*)\]\s*(.*)$")
_FIELD = re.compile(r"\*(\w+)=(\S+)")


def parse_line(line: str, profile: DeviceProfile) -> Reply:
    """Classify one line from the device; never raises."""
    text = line.strip("\r\n")
    enc = profile.encoding
    if not text.startswith(enc.reply_prefix):
        lowered = text.lower()
        for kind in (ReplyKind.HARDWARE, ReplyKind.FIRMWARE):
            if re.search(rf"\b{kind.value} \S", lowered):
                return Reply(kind, text, body=text)
        return Reply(ReplyKind.MESSAGE, text, body=text)
    rest = text[len(enc.reply_prefix) :]
    m = _REPLY.match(rest)
    msg_id = int(m.group(1)) if m and m.group(1) else None
    body = (m.group(2) if m else rest).strip()
    fields = dict(_FIELD.findall(body))
    lowered = body.lower()
    if lowered == "ok":
        kind = ReplyKind.OK
    elif body in profile.handshake.connection_replies:
        kind = ReplyKind.CONNECTION
    elif lowered.startswith(enc.error_word.lower()):
        kind = ReplyKind.ERROR
    elif lowered.startswith("battery"):
        kind = ReplyKind.BATTERY
    elif re.search(r"\bhardware \S", lowered):
        kind = ReplyKind.HARDWARE
    elif re.search(r"\bfirmware \S", lowered):
        kind = ReplyKind.FIRMWARE
    else:
        kind = ReplyKind.OTHER
    return Reply(kind, text, msg_id, body, fields)


def battery_percent(reply: Reply) -> int | None:
    value = reply.fields.get("capacity", "").rstrip("%")
    return int(value) if value.isdigit() else None


def word_after(reply: Reply, word: str) -> str:
    """``hardware <x>`` -> ``<x>`` (the rest of the line after the word)."""
    m = re.search(rf"\b{word}\s+(.+)$", reply.body, flags=re.IGNORECASE)
    return m.group(1).strip() if m else reply.body
