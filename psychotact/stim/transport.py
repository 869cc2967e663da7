"""What every link to the stimulator is (serial, BLE, the in-process simulated twin).

A leaf module: the link implementations and the channel import it; it imports none of
them, so the link modules never import each other.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from psychotact.errors import DeviceError

if TYPE_CHECKING:
    from psychotact.stim.simulator import SimulatedStimulator


class LinkLost(DeviceError):
    """The link dropped (port gone, socket closed, BLE disconnected)."""


class Link(Protocol):
    description: str

    @property
    def device(self) -> SimulatedStimulator | None:
        """The in-process simulated box behind this link (it outlives reconnects)."""
        ...

    @property
    def fresh(self) -> bool:
        """The box was just created and holds no velec definitions (nothing to overwrite)."""
        ...

    def write(self, data: bytes) -> None:
        """Send all of ``data``; return once it is on its way (raises LinkLost)."""
        ...

    def read(self, timeout_s: float) -> bytes:
        """Whatever arrived, waiting up to ``timeout_s`` real seconds; b"" if nothing."""
        ...

    def close(self) -> None: ...
