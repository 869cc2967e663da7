"""The driver's writer: plan one command, send it, check its reply, repeat.

Part of the driver: it changes the driver's state only through the state owner's
named operations (:class:`psychotact.stim.core.DriverCore`), under the core's lock and at
the time read under it (:class:`CoreLock`, which the driver's callers and the reader go
through too), and talks to the box only through the connection's channel; what it must
tell the driver goes through its :class:`Alarms`. It runs either as a thread
(:class:`RealTime`, real links) or pumped by a simulated clock (:class:`SimulatedTime`,
an in-process simulated box on simulated time: deterministic, whatever the machine load);
the same pace is how the driver's callers wait for the writer.
Errors never vanish: an error reply or a reply timeout during stimulation stops
stimulation (latched) and is kept as the state's ``last_error``.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from psychotact.errors import DeviceError, InputError
from psychotact.stim.channel import Channel, NotConnected
from psychotact.stim.clock import Clock, VirtualClock
from psychotact.stim.commands import Command, Encoder, Expect, Reply, ReplyKind
from psychotact.stim.core import Action, DriverCore
from psychotact.stim.planner import Step, clear_slot
from psychotact.stim.replies import Pending
from psychotact.stim.simlink import SimLink
from psychotact.stim.steps import StopJob
from psychotact.stim.transport import Link, NotSent

IDLE_WAKE_S = 0.05
STOP_ATTEMPTS = 3  # a device that does not acknowledge stim off this often counts as lost
T = TypeVar("T")


class CoreLock:
    """The driver core's one lock, and the clock its inputs are timed by. The driver's
    callers, the writer and the reader change the core only inside ``with lock as now``:
    the time is read under the lock, so the core's acknowledgement record follows the
    order of its changes; leaving it wakes every waiter (the idle writer, a caller's
    :meth:`wait_real`) if the core changed (:attr:`DriverCore.changes`). Reentrant."""

    def __init__(self, core: DriverCore, clock: Clock) -> None:
        self.core = core
        self.clock = clock
        self._cond = threading.Condition()
        self._woken = core.changes

    def __enter__(self) -> float:
        self._cond.acquire()
        return self.clock.now()

    def __exit__(self, *exc: object) -> None:
        try:
            if self.core.changes != self._woken:
                self._woken = self.core.changes
                self._cond.notify_all()
        finally:
            self._cond.release()

    def read(self, look: Callable[[DriverCore], T]) -> T:
        """``look(core)`` under the lock (it changes nothing)."""
        with self._cond:
            return look(self.core)

    def wait_input(self, real_s: float) -> bool:
        """The idle writer's wait: until an input its last ``next_action`` did not see
        (True; at once if one came since), or ``real_s`` real seconds pass (False)."""
        with self._cond:
            if not self.core.unseen_input():
                self._cond.wait(real_s)
            return self.core.unseen_input()

    def wait_real(self, done: Callable[[], bool], real_s: float) -> bool:
        """Until ``done()`` (True) or ``real_s`` real seconds pass or the link goes."""
        deadline = time.monotonic() + real_s
        with self._cond:
            while not done() and self.core.connected:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return done()


@dataclass(frozen=True)
class Alarms:
    """What the writer tells the driver around it (each safe from the writer's thread)."""

    stop: Callable[[str], None]  # the emergency stop: stim off now, latched
    lost: Callable[[str], None]  # the link is gone
    event: Callable[[str], None]  # a line in the traffic log
    error: Callable[[str], None]  # the state's last error (and the log)
    warning: Callable[[str], None]  # for the experimenter: it stops nothing


class Writer:
    def __init__(
        self, lock: CoreLock, channel: Channel, alarms: Alarms, gen: int, pace: Pace
    ) -> None:
        self.lock = lock
        self.core = lock.core
        self.channel = channel
        self.alarms = alarms
        self.gen = gen
        self.clock = lock.clock
        self.pace = pace  # how it runs: a thread of its own, or pumped by simulated time
        self._failed_stops = 0
        self._crashes = 0
        self._last_was_definition = False
        self._last_reply_at = self.clock.now()

    def run(self) -> None:
        """Act until the connection is over (its thread, real time) or nothing more is due
        (one pump of simulated time). Whatever goes wrong in it stops stimulation, latched,
        reported: an exception restarts the loop after a stop (the loop then runs the
        stop sequence); after ``STOP_ATTEMPTS`` of them the link counts as lost."""
        while self.gen == self.core.generation:
            try:
                while self.pace.go_on() and self._act():
                    pass
                return
            except Exception as e:
                if not self._crashed(e):
                    return

    def _crashed(self, error: Exception) -> bool:
        """The writer raised: the error noted (a queued line), then stop (stim off), latch.
        False: give up."""
        self._crashes += 1
        if self.gen != self.core.generation:
            return False
        what = f"stimulator writer failed: {type(error).__name__}: {error}"
        self.alarms.error(what)  # why, before the stop is published: a reader of the
        self.alarms.stop(what)  # stopped state finds its reason already there
        if self._crashes >= STOP_ATTEMPTS:
            self.alarms.lost(f"{what} (repeatedly)")
        return True

    # -- one action ----------------------------------------------------------------
    def _act(self) -> bool:
        """One action. False: this connection is over, or (simulated time) nothing more
        is due by the pump's end."""
        core = self.core
        if self.gen != core.generation:
            return False
        with self.lock as now:
            action = core.next_action(now)
            deadline = core.next_deadline() if action.kind == "idle" else None
        if action.fired:
            self.alarms.event(f"STOP: {action.fired}")
        if action.kind == "idle":
            return self.pace.idle(deadline)
        if action.kind == "stop":
            return self._stop()
        assert action.step is not None
        return self.pace.reach(self._send_time(action.step)) and self._send(action)

    def _send_time(self, step: Step) -> float:
        link = self.core.profile.link
        gap = link.command_gap_ms / 1000.0
        if step.command.line == "stim on" and self._last_was_definition:
            gap = max(gap, link.definition_to_stim_on_ms / 1000.0)
        return self._last_reply_at + gap

    def _send(self, action: Action) -> bool:
        core, alarms = self.core, self.alarms
        assert action.step is not None and action.encoder is not None
        command = action.step.command

        def current() -> int | None:
            with self.lock:
                return core.about_to_send(action, self.gen)

        try:
            # Stale (a newer state, a stop, new caps, another connection): plan again,
            # send nothing. Judged under the write lock, at the last moment.
            sent = self._send_planned(command, action.encoder, current)
            if sent is None:
                return True
            pending, done = sent
            with self.lock as now:
                core.mark_written(done, now)
            self._expect(pending, Expect.OK)
            self._last_reply_at = self.clock.now()
        except InputError as e:  # the gate refused the line: nothing of it was sent
            alarms.error(f"refused: {e}")
            alarms.stop(f"refused to send: {e}")
            return True
        except NotSent:  # the guardian had stopped the box and dropped it: no effect, latched
            return True
        except DeviceError as e:
            if not core.current(self.gen):
                return False
            # The command may or may not have taken effect: nothing is known until
            # stim off is acknowledged.
            with self.lock as now:
                core.failed(command.line, now)
            alarms.error(str(e))
            alarms.stop(f"device problem: {e}")
            return True
        with self.lock as now:
            core.commit(action, _at(pending, now))
        self._last_was_definition = action.step.is_definition
        return True

    # -- stopping ------------------------------------------------------------------
    def _stop(self) -> bool:
        core, alarms = self.core, self.alarms
        with self.lock:
            job = core.take_stop()
        try:
            self._stop_sequence(job)
            self._failed_stops = 0
        except DeviceError as e:
            alarms.error(f"stop sequence: {e}")
            self._failed_stops += 1
            if not core.current(self.gen) or self._failed_stops >= STOP_ATTEMPTS:
                self._finish_stop(job)  # given up: this connection is over
                if core.current(self.gen):
                    alarms.lost(f"stim off not acknowledged {self._failed_stops} times")
                    return False
            else:
                # Still pending while the replies are brought back in step: a rearm (which
                # waits for the stop) never slips in before a stim off is acknowledged.
                self._resync()
                with self.lock:
                    core.retry_stop()
        self._last_was_definition = False
        return True

    def _resync(self) -> None:
        """After a stop that failed: a query whose reply no ``ok`` can be taken for. Replies
        without ids that were out of step (a reply given up on, or lost) are in step again
        once it is answered, so the next stop's ``stim off`` can be confirmed by its own
        ok; a box that answers nothing stays unconfirmed."""
        core = self.core
        if not core.profile.handshake.query_battery:
            return
        with contextlib.suppress(DeviceError):
            self._request(core.encoder.battery())

    def _stop_sequence(self, job: StopJob[Pending]) -> None:
        """Confirm stim off, then deselect all our velecs; then the stop is done.

        ``stim off`` must be acknowledged (else this raises a DeviceError, the stop stays
        pending, and the writer decides: try again, or give the connection up). A deselect
        the box refuses with an error (a strict box, for a slot it never had) is not fatal:
        that slot is overwritten at 0 mA, unselected, instead, and a warning shown.
        """
        core = self.core
        try:
            pending = job.off_sent or self._live().send(core.encoder, core.encoder.stim_off())
            self._expect(pending, Expect.OK)
            with self.lock as now:
                core.off_acknowledged(_at(pending, now))
            for vid in core.profile.encoding.velec_ids:
                reply = self._request(core.encoder.deselect(vid))
                if reply.kind == ReplyKind.ERROR:
                    self._clear_refused_slot(vid, reply.text)
                    continue
                if not reply.answers(Expect.OK):
                    raise DeviceError(
                        f"stimulator answered the stop's deselect with {reply.text!r}"
                    )
                with self.lock as now:
                    core.deselected(vid, now)
        except DeviceError:
            raise  # not done: the caller keeps the stop pending, or gives it up
        except BaseException:
            self._finish_stop(job)  # the writer's crash path stops again and reports
            raise
        self._finish_stop(job)

    def _finish_stop(self, job: StopJob[Pending]) -> None:
        with self.lock as now:
            self.core.finish_stop(job, now)

    def _clear_refused_slot(self, vid: int, answer: str) -> None:
        core = self.core
        step = clear_slot(core.encoder, self.lock.read(DriverCore.view), vid, core.anodes)
        self._expect(self._live().send(core.encoder, step.command), Expect.OK)
        with self.lock as now:
            core.slot_now(vid, step.after.slots[vid], now)
        self.alarms.warning(
            f"the box refused to deselect velec {vid} ({answer!r}); it was overwritten at 0 mA"
        )

    # -- the channel -----------------------------------------------------------------
    def _live(self) -> Channel:
        if not self.core.current(self.gen):
            raise NotConnected("stimulator not connected")
        return self.channel

    def _send_planned(
        self, command: Command, encoder: Encoder, ready: Callable[[], int | None]
    ) -> tuple[Pending, int] | None:
        """Send a command planned with ``encoder`` if, under the write lock, the caps are
        unchanged and ``ready()`` (the action is still current: no stop, no newer state)
        gives the seq it completes; else None, nothing sent. Checked under the same lock
        the emergency stop takes, so no planned command can follow its ``stim off``."""
        channel = self._live()
        with channel.write_lock:
            if not self.core.encoder_is(encoder):
                return None
            done = ready()
            if done is None:
                return None
            return channel.send_locked(encoder, command), done

    def _expect(self, pending: Pending, expect: Expect) -> Reply:
        return self._live().expect(pending, expect)

    def _request(self, command: Command) -> Reply:
        return self._live().request(self.core.encoder, command)


def _at(pending: Pending, now: float) -> float:
    """When the box acknowledged ``pending``: its reply's time, else now."""
    return now if pending.replied_at is None else pending.replied_at


def stop_wait_real(core: DriverCore) -> float:
    """Real seconds a stop sequence may take: every command of it timing out."""
    per_command = core.profile.link.reply_timeout_ms / 1000.0
    commands = 1 + len(core.profile.encoding.velec_ids)
    return STOP_ATTEMPTS * per_command * commands + 1.0


def pace_for(lock: CoreLock, link: Link, where: str) -> Pace:
    """The one place that asks which: how a connection's writer runs, who reads its link
    and how its callers wait (:class:`RealTime`, or on a
    :class:`~psychotact.stim.clock.VirtualClock` :class:`SimulatedTime`, which runs
    only an in-process simulated box)."""
    clock = lock.clock
    if not isinstance(clock, VirtualClock):
        return RealTime(lock)
    if not isinstance(link, SimLink):
        raise InputError(
            "simulated time runs only an in-process simulated stimulator (sim://)", where=where
        )
    return SimulatedTime(clock, link)


class RealTime:
    """How a connection's writer runs, who reads its link and how its callers wait
    (chosen once, by :func:`pace_for`; nothing else asks which): here the writer and the
    reader have a thread each and callers wait on the driver core's lock; on simulated
    time, :class:`SimulatedTime`."""

    def __init__(self, lock: CoreLock) -> None:
        self.lock = lock
        self.clock = lock.clock
        self._thread: threading.Thread | None = None

    def start(self, writer: Writer) -> None:
        self._thread = threading.Thread(target=writer.run, name="stim-writer", daemon=True)
        self._thread.start()

    def end(self) -> None:
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)

    # -- the channel's side: its reader thread answers every reply -----------------------
    def start_reading(self, channel: Channel) -> None:
        channel.read_on_a_thread()

    def until_replied(self, channel: Channel, pending: Pending) -> None:
        pass  # the reader thread matches the reply; the channel's wait waits for it

    def wait(self, done: Callable[[], bool], real_s: float) -> bool:
        """Until ``done()`` (True), ``real_s`` pass, or the link goes (``done()``)."""
        return self.lock.wait_real(done, real_s)

    wait_elsewhere = wait  # from a thread that does not drive the driver (a signal's)

    # -- the writer's side: go on?, wait for something due, pace to clock time t --------
    def go_on(self) -> bool:
        return True  # the loop ends with the connection

    def idle(self, wake_at: float | None) -> bool:
        real_wait = IDLE_WAKE_S
        if wake_at is not None:
            real_wait = min(real_wait, self.clock.real(wake_at - self.clock.now()))
        self.lock.wait_input(real_wait)
        return True

    def reach(self, t: float) -> bool:
        self.clock.advance_to(t)
        return True


class SimulatedTime:
    """No thread: the clock pumps the writer on every sleep (:meth:`pump`), the box's
    replies arrive at simulated wire time and are read by whoever waits for them, and a
    caller's wait is a pump until done."""

    def __init__(self, clock: VirtualClock, link: SimLink) -> None:
        self.clock = clock
        self.link = link
        self._channel: Channel | None = None
        self._writer: Writer | None = None
        self._until = -math.inf
        self._done: Callable[[], bool] | None = None

    def start(self, writer: Writer) -> None:
        self._writer = writer
        self.clock.attach(self.pump)

    def end(self) -> None:
        self.clock.detach(self.pump)

    # -- the channel's side: read in the waiting thread, the clock moved to each arrival --
    def start_reading(self, channel: Channel) -> None:
        self._channel = channel

    def until_replied(self, channel: Channel, pending: Pending) -> None:
        """Move the clock from arrival to arrival until ``pending`` is answered, or by the
        reply timeout (on the simulated box's own time) nothing more comes."""
        deadline = self.clock.now() + channel.reply_timeout_real()
        while not pending.done and channel.is_open:
            channel.drain()
            if pending.done:
                return
            t = self.link.next_arrival()
            if t is None or t > deadline:
                self.clock.advance_to(deadline)
                return
            self.clock.advance_to(t)

    def pump(self, until: float, done: Callable[[], bool] | None = None) -> None:
        """Do everything due by clock time ``until`` (or until ``done()``), in time order.
        A command's round trip is not cut: the clock may end past ``until`` (as a real
        writer waiting for a reply would)."""
        if self._writer is not None:  # (never nested: nothing the writer calls waits)
            self._until, self._done = until, done
            self._writer.run()

    def wait(self, done: Callable[[], bool], real_s: float) -> bool:
        deadline = self.clock.now() + real_s  # real seconds are simulated ones here
        self.pump(deadline, done)
        if not done():
            self.clock.advance_to(deadline)  # as a wait that timed out
        return done()

    def wait_elsewhere(self, done: Callable[[], bool], real_s: float) -> bool:
        return done()  # the driver is its caller's to pump: only looked at

    def go_on(self) -> bool:
        assert self._channel is not None  # (started reading at the channel's opening)
        self._channel.drain()  # what the box sent by now
        return self._done is None or not self._done()

    def idle(self, wake_at: float | None) -> bool:
        due = [t for t in (wake_at, self.link.next_arrival()) if t is not None]
        if not due or min(due) > self._until:
            return False
        self.clock.advance_to(max(min(due), self.clock.now() + 1e-6))
        return True

    def reach(self, t: float) -> bool:
        if t > self._until:
            return False
        self.clock.advance_to(t)
        return True


Pace = RealTime | SimulatedTime
