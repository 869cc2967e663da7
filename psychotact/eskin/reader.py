"""The reader thread: samples -> detector -> ring buffer (+ closed loop, + recording).

One thread per e-skin. It reads blocks (chunks of frames, never lines),
runs the detector on each, writes samples and contact states into the ring
buffer, hands contact changes to the loop in the same thread (the lowest
latency path) and appends to a recording if one is open. ``stop()`` joins it.

Safety: contacts are latched, so a silent or lost e-skin would leave pads
on. When no sample arrived for ``stale_s`` the loop turns every pad off;
when the port was lost the detector also starts a new baseline once data
comes back (the stream has a gap, the old offsets may be wrong). Frames lost
on the way (a gap in their sequence counter: a full pty or TCP queue while this
process was descheduled) may have held a release transient, so at a gap every
contact is released (:meth:`ContactDetector.gap`) rather than left latched. The
samples hand over everything already queued in one block, so a reader that fell
behind catches up instead of taking a frame a block. Two figures keep a starved reader
apart from a silent e-skin: ``silent_s`` counts only the time a read found nothing (the
device sent nothing), never the time this thread waited for a CPU; ``worst_lag_s`` is how
far behind its frames the reader ran (a frame's time to the end of its block's
processing), so a live trial can say it was held up. A channel
that rails or chatters (:mod:`psychotact.eskin.health`) is excluded in the
block it is found in: its contact released, its pads off, until a new baseline.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from psychotact.errors import DeviceError
from psychotact.eskin.detector import EVENT_DTYPE, ContactDetector
from psychotact.eskin.frames import FrameProfile, ParserStats
from psychotact.eskin.health import SensorHealth
from psychotact.eskin.loop import ClosedLoop
from psychotact.eskin.ringbuffer import RingBuffer
from psychotact.eskin.samples import Block
from psychotact.eskin.strength import Strengths


class Samples(Protocol):
    profile: FrameProfile
    # Set by the samples when their port was lost (and reopened); the reader clears it once
    # it has turned the pads off and started a new baseline.
    lost: bool
    error: str | None  # what went wrong with the port, for the status line (None: nothing)

    @property
    def stats(self) -> ParserStats: ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def read(self) -> Block | None: ...


class BlockRecorder(Protocol):
    """What records the blocks (a RecordingWriter, a session's physio tap)."""

    def write(
        self, counts: np.ndarray, seq: np.ndarray, host_t: np.ndarray, events: np.ndarray
    ) -> None: ...

    def close(self) -> None: ...


class Reader:
    def __init__(
        self,
        samples: Samples,
        detector: ContactDetector,
        ring: RingBuffer,
        loop: ClosedLoop | None = None,
        stale_s: float = 0.25,
    ) -> None:
        self.samples = samples
        self.detector = detector
        self.ring = ring
        self._lock = threading.Lock()  # detector resets vs processing; the loop's hand-over
        self._loop = loop
        self.recorder: BlockRecorder | None = None
        # Called in this thread with each block's volts (n x 64) and host times (LSL); a
        # tap must only queue: it runs on the loop's path. Its failure stops nothing.
        self.taps: list[Callable[[np.ndarray, np.ndarray], None]] = []
        self.tap_error: str | None = None
        self.error: str | None = None
        self.stale_s = stale_s
        self.gaps = 0  # gaps in the frames' sequence (frames lost on the way)
        self._last_seq: int | None = None  # the newest frame's sequence counter
        self.health = SensorHealth(samples.profile)
        self.last_arrival = time.perf_counter()  # the newest block's (perf_counter)
        # the end of the newest read that found nothing after it: the e-skin was proven
        # silent from ``last_arrival`` to here (a starved reader proves nothing)
        self.heard_nothing_until = self.last_arrival
        self.worst_lag_s = 0.0  # since reset_lag(): frames' time to their processing's end
        # set once the detector is compiled and the thread reads: until then the e-skin
        # is not silent, it is not yet read (``silent_s`` is 0)
        self.reading = threading.Event()
        # the newest filtered samples: each event's strength (the coding's descriptor)
        self.strengths = Strengths(samples.profile.channels, samples.profile.sample_rate_hz)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def loop(self) -> ClosedLoop | None:
        """The closed loop the reader hands each block's contact changes to (None: none)."""
        return self._loop

    @loop.setter
    def loop(self, loop: ClosedLoop | None) -> None:
        """Hand the reader another loop (None: take it back): once this returns, the reader
        hands the loop before nothing more (it waits for the block being handled), so a
        ``loop.stop()`` after it is that loop's last change (a press it was about to be
        handed drove its pads after the stop, and no release reached it after that)."""
        with self._lock:
            self._loop = loop

    def start(self) -> None:
        """Start reading; a port that cannot be opened yet is retried by the thread."""
        with contextlib.suppress(DeviceError):  # the samples keep the reason in .error
            self.samples.open()
        # each start its own stop: a thread of an earlier start still compiling never reads
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, args=(self._stop,), name="eskin-reader", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        # a thread still compiling its detector (seconds, numba) cannot be interrupted: it
        # is not waited for; it ends as it finishes, before it reads (``_stop`` is set)
        if self._thread is not None and self.reading.is_set():
            self._thread.join(timeout=2.0)
        self.samples.close()
        with self._lock:
            if self.recorder is not None:
                self.recorder.close()
                self.recorder = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def set_recorder(self, recorder: BlockRecorder | None) -> None:
        """Start (or with None, stop) recording; the previous recording is closed."""
        with self._lock:
            old, self.recorder = self.recorder, recorder
        if old is not None:
            old.close()

    def silent_s(self) -> float:
        """How long the e-skin is proven silent: from its newest block to the newest read
        that found nothing (0 while reads find frames, however late this thread runs)."""
        return max(0.0, self.heard_nothing_until - self.last_arrival)

    def reset_lag(self) -> None:
        self.worst_lag_s = 0.0

    def replace_detector(self, detector: ContactDetector) -> None:
        """Swap in a new detector (new settings); it starts with its own baseline."""
        with self._lock:
            self.detector = detector
            self._last_seq = None

    def recalibrate(self) -> None:
        with self._lock:
            self.detector.reset()
            self.health.reset()
            self._last_seq = None

    def _strengths(self, events: np.ndarray) -> np.ndarray | None:
        """Each event's strength, from the filtered samples up to it (None: no baseline)."""
        cal = self.detector.calibration
        if cal is None:
            return None
        out = np.ones(len(events))
        for i, e in enumerate(events):
            ch = int(e["sensor"]) - 1
            out[i] = self.strengths.of(int(e["sample"]), ch, float(cal.t1[ch]), float(cal.t2[ch]))
        return out

    def _times(self, block: Block, events: np.ndarray) -> np.ndarray:
        """Each event's time: its frame's (the block's last ``len(block.seq)`` samples are
        the detector's newest; a release made at a gap or a fault dates from the block's
        first frame)."""
        if not len(block.seq):
            return np.full(len(events), block.arrival_t)
        first = self.detector.sample - len(block.seq)
        k = np.clip(events["sample"].astype(np.int64) - first, 0, len(block.seq) - 1)
        return block.host_t[k]

    def _run(self, stop: threading.Event) -> None:
        try:
            self.detector.prepare()  # numba's compile, before the first block, not in it
            if stop.is_set():
                return
            self.last_arrival = self.heard_nothing_until = time.perf_counter()
            self.reading.set()
            while not stop.is_set():
                block = self.samples.read()
                if block is not None:
                    self.last_arrival = block.arrival_t
                    self.step(block)
                    if len(block.host_t):
                        lag = time.perf_counter() - float(block.host_t[0])
                        self.worst_lag_s = max(self.worst_lag_s, lag)
                    continue
                self.heard_nothing_until = time.perf_counter()
                if self.samples.lost:
                    self.samples.lost = False
                    self._pads_off()
                    self.recalibrate()
                elif time.perf_counter() - self.last_arrival > self.stale_s:
                    self._pads_off()
        except Exception as e:  # surfaced in the status line; the loop's pads go off
            self.error = f"e-skin reader stopped: {e}"
            with contextlib.suppress(Exception):  # the stimulator may be the cause
                self._pads_off()

    def _pads_off(self) -> None:
        loop = self.loop  # read once: another thread may take it away meanwhile
        if loop is not None and loop.active_pads:
            loop.stop()

    def _healthy(
        self, counts: np.ndarray, contacts: np.ndarray, events: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The block's contacts and events without faulted channels; a channel found
        faulty now that was in contact gets its release (the loop drops its pads)."""
        health = self.health
        new = health.check(counts, events)
        if not health.mask.any():
            return contacts, events
        if len(events):
            events = events[~health.mask[events["sensor"].astype(np.int64) - 1]]
        held = self.ring.contacts_now()
        releases = [s for s in new if held[s - 1]]
        if releases:
            first = self.detector.sample - len(counts)
            release = np.array([(first, s, False) for s in releases], dtype=events.dtype)
            events = np.concatenate([release, events])
        return contacts & ~health.mask, events

    def _gaps(self, seq: np.ndarray) -> list[tuple[int, int]]:
        """Where the block's sequence counter skips (frames lost on the way): (index of
        the first frame after the gap, frames lost; 0 for a restart or a repeat)."""
        n_seq = self.samples.profile.sequence_bytes
        if not n_seq or not len(seq):
            return []
        mod = 1 << (8 * n_seq)
        s = seq.astype(np.int64)
        prev = s[0] - 1 if self._last_seq is None else self._last_seq
        self._last_seq = int(s[-1])
        skipped = (s - np.concatenate(([prev], s[:-1])) - 1) % mod
        cuts = np.flatnonzero(skipped).tolist()
        return [(k, int(skipped[k]) if skipped[k] < mod // 2 else 0) for k in cuts]

    def step(self, block: Block) -> None:
        """Detect a block; at a gap in its frames' sequence the detector releases every
        contact (:meth:`ContactDetector.gap`): a lost release must not latch a pad on."""
        start = 0
        released = np.empty(0, EVENT_DTYPE)
        for cut, lost in self._gaps(block.seq):
            if cut > start:
                self._step(block.part(start, cut), released)
                released = np.empty(0, EVENT_DTYPE)
            with self._lock:
                released = np.concatenate([released, self.detector.gap(lost)])
            self.gaps += 1
            start = cut
        self._step(block.part(start, len(block.seq)) if start else block, released)

    def _step(self, block: Block, released: np.ndarray) -> None:
        profile = self.samples.profile
        with self._lock:
            volts = profile.to_volts(block.counts)
            res = self.detector.process(volts)
            if res.filtered is not None:
                self.strengths.write(res.filtered, self.detector.sample - len(volts))
            contacts, events = self._healthy(block.counts, res.contacts, res.events)
            if len(released):
                events = np.concatenate([released, events])
            self.ring.write(block.counts, contacts, block.host_t)
            loop = self._loop  # under the lock: the hand-over waits for this block
            if loop is not None and len(events):
                loop.on_changes(events, self._times(block, events), self._strengths(events))
            if self.recorder is not None:
                self.recorder.write(block.counts, block.seq, block.host_t, events)
        for tap in list(self.taps):
            try:
                tap(volts, block.host_t)
            except Exception as e:
                self.tap_error = f"{e!r}"
