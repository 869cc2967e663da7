"""The e-skin frame format and a parser that reads chunks and resynchronises.

The real board's framing is not public, so the format is a profile
(``FrameProfile``). The documented default, ``DEFAULT_PROFILE``:

| bytes | field |
|---|---|
| 2 | sync word ``A5 5A`` |
| 2 | sequence counter, uint16 little-endian, +1 per frame, wraps at 65536 |
| 128 | 64 channels, int16 little-endian, channel 1 first |
| 2 | CRC-16/XMODEM (poly 0x1021, init 0) of the sequence counter and the samples |

134 bytes per frame, 268 kB/s at 2 kHz. Volts = counts x ``scale_v``.

The parser never reads lines: it is fed chunks of any size, keeps the tail
of a partial frame, checks the CRC, skips garbage one byte at a time until a
sync word starts a valid frame, and counts frames lost on the way from gaps
in the sequence counter. It never raises on bad bytes.
"""

from __future__ import annotations

import binascii
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from psychotact.model.detector import SAMPLE_RATE_HZ

N_CHANNELS = 64


class FrameProfile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = "default"
    sync: str = Field(default="A55A", description="sync bytes as hex")
    channels: int = Field(default=N_CHANNELS, ge=1, le=256)
    sample_type: Literal["int16", "uint16"] = "int16"
    byte_order: Literal["little", "big"] = "little"
    sequence_bytes: Literal[0, 1, 2] = 2
    checksum: Literal["crc16-xmodem", "sum8", "none"] = "crc16-xmodem"
    scale_v: float = Field(default=1e-4, gt=0.0, description="volts per count")
    # uint16 samples are centred on this count before scaling (0 for int16).
    zero_count: int = 0
    sample_rate_hz: int = Field(default=SAMPLE_RATE_HZ, ge=1, le=100_000)

    @field_validator("sync")
    @classmethod
    def _hex(cls, v: str) -> str:
        try:
            raw = bytes.fromhex(v)
        except ValueError as e:
            raise ValueError(f"sync must be hex bytes, e.g. A55A ({e})") from None
        if not raw:
            raise ValueError("sync must have at least one byte")
        return v.upper()

    @property
    def sync_bytes(self) -> bytes:
        return bytes.fromhex(self.sync)

    @property
    def checksum_bytes(self) -> int:
        return {"crc16-xmodem": 2, "sum8": 1, "none": 0}[self.checksum]

    @property
    def sample_dtype(self) -> np.dtype:
        kind = "i2" if self.sample_type == "int16" else "u2"
        return np.dtype(("<" if self.byte_order == "little" else ">") + kind)

    @property
    def frame_bytes(self) -> int:
        return len(self.sync_bytes) + self.sequence_bytes + 2 * self.channels + self.checksum_bytes

    def to_volts(self, counts: np.ndarray) -> np.ndarray:
        return (counts.astype(np.float64) - self.zero_count) * self.scale_v


DEFAULT_PROFILE = FrameProfile()
PROFILES: dict[str, FrameProfile] = {"default": DEFAULT_PROFILE}


def _checksum(profile: FrameProfile, body: bytes) -> bytes:
    if profile.checksum == "crc16-xmodem":
        return binascii.crc_hqx(body, 0).to_bytes(2, profile.byte_order)
    if profile.checksum == "sum8":
        return bytes([sum(body) & 0xFF])
    return b""


def encode_frames(profile: FrameProfile, first_seq: int, counts: np.ndarray) -> bytes:
    """Frames for ``counts`` (n, channels), sequence numbers from ``first_seq``."""
    counts = np.asarray(counts)
    if counts.ndim != 2 or counts.shape[1] != profile.channels:
        raise ValueError(f"counts must be (n, {profile.channels}), got {counts.shape}")
    data = counts.astype(profile.sample_dtype)
    seq_mod = 1 << (8 * profile.sequence_bytes) if profile.sequence_bytes else 1
    out = bytearray()
    sync = profile.sync_bytes
    for i, row in enumerate(data):
        seq = ((first_seq + i) % seq_mod).to_bytes(profile.sequence_bytes, profile.byte_order)
        body = seq + row.tobytes()
        out += sync + body + _checksum(profile, body)
    return bytes(out)


@dataclass
class ParserStats:
    frames: int = 0
    # frames missing according to the sequence counter (lost on the way)
    dropped: int = 0
    # candidate frames refused by the checksum
    corrupt: int = 0
    # bytes thrown away while looking for a sync word
    skipped_bytes: int = 0


@dataclass
class Parsed:
    counts: np.ndarray  # (n, channels) in the profile's sample type
    seq: np.ndarray  # (n,) uint32 sequence counters (0 when the profile has none)


@dataclass
class FrameParser:
    profile: FrameProfile = DEFAULT_PROFILE
    stats: ParserStats = field(default_factory=ParserStats)
    _buf: bytearray = field(default_factory=bytearray)
    _last_seq: int | None = None

    def feed(self, chunk: bytes) -> Parsed:
        """Parse every whole frame in the bytes so far; keep a partial tail."""
        p = self.profile
        self._buf += chunk
        buf = self._buf
        sync, size = p.sync_bytes, p.frame_bytes
        n_sync, n_seq, n_ck = len(sync), p.sequence_bytes, p.checksum_bytes
        bodies: list[bytes] = []
        seqs: list[int] = []
        pos = 0
        end = len(buf)
        while end - pos >= size:
            if buf[pos : pos + n_sync] != sync:
                nxt = buf.find(sync, pos + 1)
                if nxt < 0:
                    # keep a possible sync prefix at the very end
                    keep = max(end - n_sync + 1, pos + 1)
                    self.stats.skipped_bytes += keep - pos
                    pos = keep
                    break
                self.stats.skipped_bytes += nxt - pos
                pos = nxt
                continue
            body = bytes(buf[pos + n_sync : pos + size - n_ck])
            if n_ck and buf[pos + size - n_ck : pos + size] != _checksum(p, body):
                self.stats.corrupt += 1
                self.stats.skipped_bytes += 1
                pos += 1
                continue
            bodies.append(body)
            seqs.append(int.from_bytes(body[:n_seq], p.byte_order) if n_seq else 0)
            pos += size
        del buf[:pos]
        self._count(seqs)
        if not bodies:
            return Parsed(np.empty((0, p.channels), p.sample_dtype), np.empty(0, np.uint32))
        raw = np.frombuffer(b"".join(bodies), dtype=np.uint8).reshape(len(bodies), -1)
        counts = raw[:, n_seq:].copy().view(p.sample_dtype).reshape(len(bodies), p.channels)
        return Parsed(counts, np.asarray(seqs, dtype=np.uint32))

    def _count(self, seqs: list[int]) -> None:
        n_seq = self.profile.sequence_bytes
        self.stats.frames += len(seqs)
        if not n_seq or not seqs:
            return
        mod = 1 << (8 * n_seq)
        prev = self._last_seq
        for s in seqs:
            if prev is not None:
                gap = (s - prev - 1) % mod
                # a jump of half the counter range is a restart (or a repeat), not a loss
                if gap < mod // 2:
                    self.stats.dropped += gap
            prev = s
        self._last_seq = prev
