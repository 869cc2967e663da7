"""A fixed-size ring of the newest samples and contact states, written by one thread.

The reader thread appends blocks; the UI and other readers take snapshots
(``latest``) under a lock held only for a copy. Nothing is ever queued per
sample, so a slow reader cannot make the writer fall behind.
"""

from __future__ import annotations

import threading

import numpy as np

from psychotact.eskin.frames import N_CHANNELS


class RingBuffer:
    def __init__(self, capacity: int = 20_000, channels: int = N_CHANNELS) -> None:
        self.capacity = capacity
        self.channels = channels
        self._counts = np.zeros((capacity, channels), np.int16)
        self._contacts = np.zeros((capacity, channels), bool)
        self._host_t = np.zeros(capacity)
        self._lock = threading.Lock()
        self.total = 0  # samples ever written
        self._contact_now = np.zeros(channels, bool)

    def write(self, counts: np.ndarray, contacts: np.ndarray, host_t: np.ndarray) -> None:
        n = len(counts)
        if n == 0:
            return
        keep = min(n, self.capacity)
        with self._lock:
            idx = (self.total + n - keep + np.arange(keep)) % self.capacity
            self._counts[idx] = counts[-keep:]
            self._contacts[idx] = contacts[-keep:]
            self._host_t[idx] = host_t[-keep:]
            self.total += n
            self._contact_now = contacts[-1].copy()

    def contacts_now(self) -> np.ndarray:
        with self._lock:
            return self._contact_now.copy()

    def latest(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The newest (up to) n samples: counts, contacts, host times, oldest first."""
        with self._lock:
            n = min(n, self.total, self.capacity)
            idx = (self.total - n + np.arange(n)) % self.capacity
            return self._counts[idx].copy(), self._contacts[idx].copy(), self._host_t[idx].copy()
