"""The closed loop: contact changes -> the subject's mapping -> pads -> the stimulator driver.

Called from the reader thread right after detection, once per block that
changed any contact (never per sample). Pads without a calibrated amplitude
(or with 0 mA) are shown but never driven; the driver enforces the device
limit and the caps again. A refused command turns every pad off.
Latency: from the host time the sample that completed a detection arrived
to the moment ``set_active`` returned (the command handed to the link's
writer; the link's own transmission time is not included).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Mapping as MappingABC

import numpy as np

from psychotact.model.driver import PadDriver
from psychotact.model.mapping import Mapping


class ClosedLoop:
    def __init__(
        self,
        mapping: Mapping,
        driver: PadDriver | None,
        amplitudes: MappingABC[int, float],
        width_us: int = 100,
        keep: int = 10_000,
    ) -> None:
        self.mapping = mapping
        self.driver = driver
        self.amplitudes = dict(amplitudes)
        self.width_us = width_us
        self._contacts: set[int] = set()
        self._pads: frozenset[int] = frozenset()
        self._driven: frozenset[int] = frozenset()
        self._lat: deque[float] = deque(maxlen=keep)
        self._lock = threading.Lock()
        self.last_error: str | None = None
        self.commands = 0

    @property
    def active_pads(self) -> frozenset[int]:
        """The pads the mapping gives for the contacts now (what the UI lights)."""
        return self._pads

    @property
    def driven_pads(self) -> frozenset[int]:
        """Of those, the pads sent to the stimulator: only pads with an amplitude above 0."""
        return self._driven

    def on_changes(self, events: np.ndarray, arrival_t: float) -> None:
        """Apply contact changes (EVENT_DTYPE) of samples that arrived at ``arrival_t``."""
        if not len(events):
            return
        with self._lock:
            for e in events:
                sid = int(e["sensor"])
                self._contacts.add(sid) if e["contact"] else self._contacts.discard(sid)
            self._pads = self.mapping.pads_for(self._contacts)
            driven = frozenset(p for p in self._pads if self.amplitudes.get(p, 0.0) > 0.0)
            if driven == self._driven:
                return
            self._driven = driven
            if self.driver is not None:
                drives = {p: self.amplitudes[p] for p in sorted(driven)}
                try:
                    self.driver.set_active(drives, width_us=self.width_us)
                except Exception as e:  # refused (cap, latched stop, lost link): all off
                    self.last_error = str(e)
                    self._all_off()
                    return
                self.commands += 1
            self._lat.append(1000.0 * (time.perf_counter() - arrival_t))

    def _all_off(self) -> None:
        self._contacts.clear()
        self._pads = self._driven = frozenset()
        if self.driver is not None:
            try:
                self.driver.all_off()
            except Exception as e:  # the driver's own stop paths (e-stop, link loss) still hold
                self.last_error = (
                    f"{self.last_error}; all off failed: {e}" if self.last_error else str(e)
                )

    def latencies_ms(self) -> np.ndarray:
        with self._lock:
            return np.array(self._lat)

    def latency_summary(self) -> tuple[float, float] | None:
        lat = self.latencies_ms()
        if not len(lat):
            return None
        return float(np.percentile(lat, 50)), float(np.percentile(lat, 99))

    def stop(self) -> None:
        """Every pad off; contacts forgotten (the next change starts from nothing)."""
        with self._lock:
            self._all_off()
