"""Matching replies to commands: every command waits for its own reply.

Without message ids replies come back in order, so a FIFO of outstanding commands
matches them; with ids (profile ``message_ids``) the ``Re:[k]`` echo does.
Lines that answer nothing are unsolicited device messages.

Without ids a reply that comes after its command was given up on (the reply timeout)
looks like the reply to the next command: ``Re:[] ok`` is ``Re:[] ok``. So every command
given up on still owes its reply, and that many replies are taken as late (they answer
nothing) before the in-order match starts again. A reply that never comes at all leaves
every later command unanswered: the link counts as lost, never as confirmed.
"""

from __future__ import annotations

import threading
from collections import deque

from psychotact.errors import DeviceError
from psychotact.stim.commands import Command, Expect, Reply


class Pending:
    """One command on its way; ``wait`` returns its reply or raises."""

    def __init__(self, command: Command, msg_id: int | None, sent_at: float) -> None:
        self.command = command
        self.msg_id = msg_id
        self.sent_at = sent_at
        self._done = threading.Event()
        self.reply: Reply | None = None
        self.replied_at: float | None = None  # clock time the reply arrived
        self.error: DeviceError | None = None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def resolve(self, reply: Reply, at: float | None = None) -> None:
        self.reply = reply
        self.replied_at = at
        self._done.set()

    def fail(self, error: DeviceError) -> None:
        self.error = error
        self._done.set()

    def wait(self, real_timeout_s: float) -> Reply:
        if not self._done.wait(real_timeout_s):
            raise DeviceError(f"no reply to {self.command.line[:60]!r} within the reply timeout")
        if self.error is not None:
            raise self.error
        assert self.reply is not None
        return self.reply


class ReplyMatcher:
    def __init__(self, use_ids: bool) -> None:
        self.use_ids = use_ids
        self._lock = threading.Lock()
        self._outstanding: deque[Pending] = deque()
        self._next_id = 0
        self._owed = 0  # without ids: replies still due to commands given up on

    def new_id(self) -> int | None:
        if not self.use_ids:
            return None
        with self._lock:
            self._next_id = (self._next_id + 1) % 256
            return self._next_id

    def add(self, pending: Pending) -> None:
        with self._lock:
            self._outstanding.append(pending)

    def forget(self, pending: Pending) -> None:
        """A command given up on (timed out): its late reply must not answer the next one."""
        with self._lock:
            if pending not in self._outstanding:
                return
            if self.use_ids:
                self._outstanding.remove(pending)
                return
            # In-order matching cannot tell a late reply from the next one's: every
            # command outstanding (this one, any before it and any after it, whose waiters
            # give up in turn) still owes a reply that answers none of the commands to come.
            self._owed += len(self._outstanding)
            self._outstanding.clear()

    def take_late(self, reply: Reply) -> bool:
        """Is this ``ok`` owed to a command given up on? Then it is taken as that late
        reply, answering nothing. (Only an ok: a reply no ok can be mistaken for, such as a
        battery reading, is matched by its kind instead; see :meth:`match`.)"""
        with self._lock:
            if self.use_ids or not self._owed or not reply.answers(Expect.OK):
                return False
            self._owed -= 1
            return True

    def expects(self, kind: str) -> bool:
        """Does the oldest outstanding command wait for a reply of this kind?"""
        with self._lock:
            return bool(self._outstanding) and self._outstanding[0].command.expect.value == kind

    def match(self, reply: Reply) -> Pending | None:
        lost: list[Pending] = []
        with self._lock:
            if self.use_ids and reply.msg_id is not None:
                for p in self._outstanding:
                    if p.msg_id == reply.msg_id:
                        self._outstanding.remove(p)
                        return p
                return None
            if self._owed and not self.use_ids:
                # Out of step, a reply of a kind only one command waits for (a battery
                # reading): in order, every reply before it has come or never will. It
                # answers that command, the ones ahead of it lost theirs, and the match is
                # in step again.
                found = next(
                    (
                        i
                        for i, p in enumerate(self._outstanding)
                        if p.command.expect != Expect.OK and reply.answers(p.command.expect)
                    ),
                    None,
                )
                if found is None:
                    return None
                lost = [self._outstanding.popleft() for _ in range(found)]
                self._owed = 0
            pending = self._outstanding.popleft() if self._outstanding else None
        for p in lost:
            p.fail(DeviceError(f"no reply to {p.command.line[:60]!r}: replies were out of step"))
        return pending

    def fail_all(self, error: DeviceError) -> None:
        with self._lock:
            pending, self._outstanding = list(self._outstanding), deque()
        for p in pending:
            p.fail(error)
