"""What the driver reports (a snapshot) and what it is asked for. Pure data."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from psychotact.errors import DeviceError
from psychotact.stim.commands import PadDrive


@dataclass(frozen=True)
class Identity:
    connection: str  # "new connection" / "re-connection"
    hardware: str | None = None
    firmware: str | None = None
    battery_pct: int | None = None

    def __str__(self) -> str:
        parts = [self.connection]
        if self.hardware:
            parts.append(f"hardware {self.hardware}")
        if self.firmware:
            parts.append(f"firmware {self.firmware}")
        if self.battery_pct is not None:
            parts.append(f"battery {self.battery_pct}%")
        return ", ".join(parts)


class NotConnected(DeviceError):
    """The link is down or closed; ``reconnect()`` first."""


class StimulationStopped(DeviceError):
    """Stimulation is latched off (emergency stop, watchdog, error) until ``rearm()``."""


@dataclass(frozen=True)
class StimState:
    link: str  # "connected" | "disconnected" | "closed"
    url: str
    identity: Identity | None
    stopped: bool
    stop_reason: str | None
    desired: Mapping[int, PadDrive]
    active: Mapping[int, PadDrive]  # what the device acknowledged it runs (acks.py)
    frequency_hz: int | None
    last_error: str | None
    messages: tuple[str, ...] = ()
    bytes_sent: int = 0
    commands_sent: int = 0
    seq: int = 0
    seq_written: int = 0
    traffic_error: str | None = None  # the traffic log could not write its file
    seq_acknowledged: int = 0  # states up to this one are confirmed or superseded (acks.py)
    acknowledged_known: bool = True  # False: what the box runs is not known (see acks)
    stop_pending: bool = False  # a stop sequence asked for and not yet done (rearm waits)

    @property
    def stimulating(self) -> bool:
        return bool(self.active)


@dataclass
class Wanted:
    pads: dict[int, PadDrive] = field(default_factory=dict)
    seq: int = 0
    frequency_hz: int | None = None
    pulse_seq: int | None = None  # the pulse state's seq, until its end is scheduled
    pulse_ms: float = 0.0
    off_at: float | None = None  # clock time the pulse ends
