"""One open link's traffic: framing, the reader thread, reply matching, the traffic log.

A channel lives for one connection. Writes are serialised by ``write_lock`` so a
line is never interleaved with another; the emergency stop takes the same lock
and therefore goes out right after the byte string in flight.

Who reads the link is the connection's :class:`Reading` (the writer's pace, chosen once
at connect): a reader thread of the channel's own, or, on simulated time (an in-process
simulated box on a :class:`~psychotact.stim.clock.VirtualClock`), whoever waits for a
reply, the clock moving to the moment it arrives. The channel never asks which.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

from psychotact.errors import DeviceError
from psychotact.stim.clock import Clock
from psychotact.stim.commands import Command, Encoder, Expect, Reply, parse_line
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.replies import Pending, ReplyMatcher
from psychotact.stim.state import NotConnected
from psychotact.stim.traffic import EVENT, RECEIVED, SENT, TrafficLog
from psychotact.stim.transport import Link, LinkLost, StoppedElsewhere

log = logging.getLogger(__name__)

READ_WAKE_S = 0.05  # real seconds a read waits, so a closing channel is noticed
CATCH_UP_S = 1.0  # longest a reply timeout waits for the reader to look at the link once more


class Reading(Protocol):
    """Who reads a channel's link (:class:`psychotact.stim.writer.RealTime` or
    :class:`~psychotact.stim.writer.SimulatedTime`)."""

    def start_reading(self, channel: Channel) -> None:
        """From now on ``channel``'s lines are read (:meth:`Channel.read_on_a_thread`, or
        :meth:`Channel.drain` by whoever waits)."""
        ...

    def until_replied(self, channel: Channel, pending: Pending) -> None:
        """Before a wait for ``pending``'s reply: let it come (or its timeout pass)."""
        ...


class Channel:
    def __init__(
        self,
        link: Link,
        profile: DeviceProfile,
        clock: Clock,
        traffic: TrafficLog,
        *,
        on_message: Callable[[str, bool], None],
        on_lost: Callable[[str], None],
        on_stopped: Callable[[StoppedElsewhere], None] = lambda _stop: None,
        reading: Reading,
    ) -> None:
        """``reading``: who reads the link (started here); ``on_stopped``: the link says
        the box was stopped from outside (the guardian), after every line read before it."""
        self.link = link
        self.profile = profile
        self.clock = clock
        self.traffic = traffic
        self.write_lock = threading.Lock()
        self.bytes_sent = 0
        self.commands_sent = 0
        self._matcher = ReplyMatcher(profile.encoding.message_ids)
        self._on_message = on_message
        self._on_lost = on_lost
        self._on_stopped = on_stopped
        self._open = True
        self._buf = b""
        self._reading = reading
        self._reads = 0  # reads the reader thread has finished
        self._read_cond = threading.Condition()
        self._reader: threading.Thread | None = None
        reading.start_reading(self)

    def read_on_a_thread(self) -> None:
        """Start the channel's reader thread (real time)."""
        self._reader = threading.Thread(target=self._read_loop, name="stim-reader", daemon=True)
        self._reader.start()

    def reply_timeout_real(self) -> float:
        # Real seconds, never on the driver's clock: a box does not answer faster because
        # a session runs accelerated, and a slow clock must not let late replies count.
        return self.profile.link.reply_timeout_ms / 1000.0

    # -- writing -------------------------------------------------------------------
    def send(self, encoder: Encoder, command: Command) -> Pending:
        with self.write_lock:
            return self.send_locked(encoder, command)

    def send_locked(self, encoder: Encoder, command: Command) -> Pending:
        if not self._open:
            raise NotConnected("stimulator not connected")
        msg_id = self._matcher.new_id()
        data = encoder.frame(command, msg_id)
        pending = Pending(command, msg_id, self.clock.now())
        self._matcher.add(pending)  # before the write: the reply may come back at once
        try:
            self.link.write(data)
        except Exception as e:  # LinkLost, or any fault of a link: the link is gone
            why = str(e) if isinstance(e, LinkLost) else f"write failed: {type(e).__name__}: {e}"
            log.warning("stimulator link lost on write: %s", why, exc_info=e)
            self._lose(why)
            raise NotConnected(why) from e
        self.bytes_sent += len(data)
        self.commands_sent += 1
        # Logged after the wire write, never before: the log cannot hold back a command.
        self.traffic.record(SENT, data.decode("ascii"), pending.sent_at)
        return pending

    def request(self, encoder: Encoder, command: Command) -> Reply:
        """Send and return the reply, of whatever kind."""
        return self.wait(self.send(encoder, command))

    def wait(self, pending: Pending) -> Reply:
        self._reading.until_replied(self, pending)
        try:
            return pending.wait(self.reply_timeout_real())
        except DeviceError:
            if not pending.done and self._caught_up() and pending.done:
                return pending.wait(0.0)  # its reply (or its own failure) came, unread
            self._matcher.forget(pending)
            raise

    def _caught_up(self) -> bool:
        """Wait until the reader has finished a read begun after now: a reply that came in
        time but lay unread (this process did not run: stopped, or starved of the
        processor) is then matched, and only a reply that is not there times out."""
        if self._reader is None or self._reader is threading.current_thread():
            return False
        deadline = time.monotonic() + CATCH_UP_S
        with self._read_cond:
            target = self._reads + 2  # the read under way may have begun before now
            while self._reads < target and self._open:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._read_cond.wait(left)
        return True

    def expect(self, pending: Pending, expect: Expect) -> Reply:
        reply = self.wait(pending)
        if not reply.answers(expect):
            raise DeviceError(
                f"stimulator answered {pending.command.line[:40]!r} with {reply.text!r}"
            )
        return reply

    def fail_outstanding(self, error: DeviceError) -> None:
        """Every command still waiting for its reply gets ``error`` instead (write lock
        held: after the guardian's stop, none of them reached the box)."""
        self._matcher.fail_all(error)

    def write_raw(self, data: bytes) -> None:
        """Best effort, no reply expected: the last words to a link already lost."""
        with contextlib.suppress(Exception):
            self.link.write(data)

    # -- reading -------------------------------------------------------------------
    def _read_loop(self) -> None:
        while self._open and self._read(READ_WAKE_S):
            with self._read_cond:
                self._reads += 1
                self._read_cond.notify_all()

    def _read(self, timeout_s: float) -> bool:
        """Read what arrived (waiting up to ``timeout_s``); False once the link is lost."""
        try:
            chunk = self.link.read(timeout_s)
        except StoppedElsewhere as stop:
            self._on_stopped(stop)
            return True
        except Exception as e:  # LinkLost, or any fault of a link: the link is gone
            if not self._open:  # closed here (close() says so first): nothing was lost
                return False
            log.warning("stimulator link lost on read: %s", e, exc_info=e)
            self._lose(str(e) if isinstance(e, LinkLost) else f"read failed: {e!r}")
            return False
        if chunk:
            self._buf += chunk
            *lines, self._buf = self._buf.split(b"\n")
            for raw in lines:
                text = raw.decode("ascii", "replace").strip("\r")
                if text.strip():
                    self._on_line(text)
        return True

    def drain(self) -> None:
        """No reader thread: take in, in the caller's thread, every line arrived by now."""
        if self._open:
            self._read(0.0)

    @property
    def is_open(self) -> bool:
        return self._open

    def _on_line(self, text: str) -> None:
        now = self.clock.now()
        self.traffic.record(RECEIVED, text, now)
        reply = parse_line(text, self.profile)
        is_reply = reply.is_reply
        if is_reply and not text.startswith(self.profile.encoding.reply_prefix):
            # A bare "hardware X" line answers "hardware ?" only; otherwise it is a message.
            is_reply = self._matcher.expects(reply.kind.value)
        if is_reply and self._matcher.take_late(reply):
            # The reply to a command given up on: it confirms nothing sent since.
            self.traffic.record(EVENT, f"late reply (its command timed out): {text}", now)
            return
        pending = self._matcher.match(reply) if is_reply else None
        if pending is not None:
            pending.resolve(reply, now)
            return
        self.traffic.record(
            EVENT, f"{'unexpected reply' if is_reply else 'device'}: {text}", self.clock.now()
        )
        try:
            self._on_message(text, is_reply)
        except Exception as e:  # a listener's bug must not kill the reader (replies stop)
            log.error("message listener failed", exc_info=e)
            self.traffic.record(EVENT, f"message listener failed: {e!r}", self.clock.now())

    # -- ending --------------------------------------------------------------------
    def _lose(self, why: str) -> None:
        if not self._open:
            return
        self._open = False
        self._matcher.fail_all(NotConnected(f"stimulator link lost: {why}"))
        self._on_lost(why)

    def close(self) -> None:
        self._open = False
        self._matcher.fail_all(NotConnected("stimulator link closed"))
        self.link.close()
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=2.0)
