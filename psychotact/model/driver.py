"""The pad-state API of a stimulator driver, as its users see it. A Protocol only.

The closed loop (``eskin.loop``) and a session's deliverer (``session.stimulus``, which
adds what it reads besides) drive pads through this; ``stim.driver.Stimulator`` is the
implementation. It sits here, below both, so neither package imports the other.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol


class PadDriver(Protocol):
    def set_active(self, pads: Mapping[int, float], width_us: int | None = None) -> int:
        """These pads on (mA), every other pad off; the state's number."""
        ...

    def all_off(self) -> int: ...
