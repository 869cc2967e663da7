"""A stand-in for pylsl whose outlets fail or hang on command (the side-channel tests)."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace
from typing import Any


class Node:
    def append_child_value(self, name: str, value: str) -> Node:
        return self

    def append_child(self, name: str) -> Node:
        return self


class FakeLsl:
    """``mode``: "ok" keeps what is pushed; "raise" fails every push; "hang" blocks it."""

    def __init__(self, mode: str = "ok") -> None:
        self.mode = mode
        self.release = threading.Event()  # lets hung pushes go at the test's end
        self.pushed: list[tuple[str, Any, float]] = []
        fake = self

        class StreamInfo:
            def __init__(self, name: str, *args: Any) -> None:
                self.name = name

            def desc(self) -> Node:
                return Node()

        class StreamOutlet:
            def __init__(self, info: StreamInfo) -> None:
                self.name = info.name

            def _push(self, data: Any, t: float) -> None:
                if fake.mode == "raise":
                    raise RuntimeError("the network went away")
                if fake.mode == "hang":
                    fake.release.wait()
                fake.pushed.append((self.name, data, t))

            push_sample = push_chunk = _push

            def wait_for_consumers(self, timeout: float) -> bool:
                return True

            def have_consumers(self) -> bool:
                return False

        self.module = SimpleNamespace(
            StreamInfo=StreamInfo, StreamOutlet=StreamOutlet, local_clock=time.monotonic
        )
