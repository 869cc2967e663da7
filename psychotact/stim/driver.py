"""The stimulator driver: handshake, pad state, coalescing, replies, emergency stop.

Synchronous and thread-safe. Callers set the wanted pad state (:meth:`set_active`)
from any thread; a writer thread (:mod:`psychotact.stim.writer`) turns the
difference between what the device is known to run and the newest wanted state
into one short command at a time (:mod:`psychotact.stim.planner`), waits for each
reply and plans again, so stale states are never sent. :meth:`emergency_stop`
writes ``stim off`` right after the byte string in flight, ahead of anything planned.

Planned, written, acknowledged. ``set_active`` returns the wanted state's number;
``on_state_written(seq, t)`` says its last byte is on the wire (not that the box took
it). What the box *acknowledged* (``Re:[] ok`` to the command that made it) is
``state.active`` now and, with times, :meth:`Stimulator.acknowledged` /
``on_acknowledged`` (:class:`psychotact.stim.acks.Acknowledged` entries: from ``t`` on
the box runs ``pads``). Judge delivery from those, never from the plan. An
entry with ``known=False`` means the driver no longer knows what the box runs: the
link was lost, a velec command failed, or a reply answered nothing (another program
on the box, or replies out of step), which also stops stimulation.

Timing: pulses, pacing and the watchdog run on ``clock`` (a session may accelerate it);
reply timeouts are real time, always (``profile.link.reply_timeout_ms``).

Faults: the link (``link_factory``) and the traffic log (``traffic``) are injected, so
tests can wrap either (:mod:`psychotact.stim.faults`). Whatever fails (an exception from
a link or the writer thread, an error reply, a late or garbled reply, a log that cannot
be written), stimulation stops with ``stim off`` first and stays latched until
:meth:`Stimulator.rearm`; ``state.stop_reason`` / ``state.last_error`` say why. A stop
the box never acknowledged is said plainly: ``MAY_BE_ON``, on stderr at close.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path

from psychotact.errors import DeviceError, InputError
from psychotact.stim.acks import AckLog, Acknowledged
from psychotact.stim.channel import Channel, NotConnected
from psychotact.stim.clock import Clock, MonotonicClock, wait_until
from psychotact.stim.commands import Command, Encoder, Expect, PadDrive, Reply
from psychotact.stim.handshake import Identity, handshake
from psychotact.stim.link import Link, open_link
from psychotact.stim.numbers import amp_from_steps, quantise_amp, quantise_width
from psychotact.stim.planner import DeviceView, Planner, next_step
from psychotact.stim.profile import DeviceProfile, load_profile
from psychotact.stim.replies import Pending
from psychotact.stim.safety import Caps, Watchdog, check_amp, check_pad, check_width
from psychotact.stim.state import StimState, StimulationStopped, Wanted
from psychotact.stim.traffic import EVENT, TrafficLog

__all__ = [
    "MAY_BE_ON",
    "Acknowledged",
    "NotConnected",
    "StimState",
    "StimulationStopped",
    "Stimulator",
    "open_stimulator",
]

STOP_LOCK_S = 2.0  # longest an emergency stop waits for the byte string in flight
MAY_BE_ON = "the box may still be stimulating: switch it off"


def warn_stderr(text: str) -> None:
    print(f"psychotact: WARNING: {text}", file=sys.stderr, flush=True)


class Stimulator:
    def __init__(
        self,
        link_factory: Callable[[], Link],
        profile: DeviceProfile,
        caps: Caps,
        *,
        url: str = "",
        anodes: tuple[int, ...] = (),
        watchdog_s: float | None = None,
        traffic: TrafficLog | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.profile = profile
        self.url = url
        self.clock = clock or MonotonicClock()
        for pad in anodes:
            check_pad(pad, profile.pad_count)
        self.anodes = tuple(sorted(anodes))
        self.traffic = traffic or TrafficLog()
        self.traffic.on_error = self._traffic_failed
        self.encoder = Encoder(profile, caps)
        # Called on the writer thread with the driver's lock held: never call the driver.
        self.on_state_written: Callable[[int, float], None] | None = None  # on the wire
        self.on_acknowledged: Callable[[Acknowledged], None] | None = None  # confirmed
        self.on_message: Callable[[str], None] | None = None
        # Where a stop the box never acknowledged is said at close (stderr by default).
        self.warn: Callable[[str], None] = warn_stderr
        # How a wanted state becomes commands; the link benchmark swaps in naive_step.
        self.planner: Planner = next_step
        self._link_factory = link_factory
        self._channel: Channel | None = None
        self._sim_device = None
        self._cond = threading.Condition()
        self._wanted = Wanted()
        self._view = DeviceView.unknown(profile.encoding.velec_ids)
        self._acks = AckLog()
        # Was the last stim off acknowledged with nothing that can stimulate sent since?
        self._off_confirmed = True
        self._warned = False
        self._link_state = "closed"
        self._identity: Identity | None = None
        self._stopped = False
        self._stop_reason: str | None = None
        self._stop_requests = 0  # emergency stops asked for ...
        self._stops_done = 0  # ... and how many of them the last finished stop sequence covered
        self._stop_off_sent: Pending | None = None
        self._last_error: str | None = None
        self._messages: deque[str] = deque(maxlen=50)
        self._seq_written = 0
        self._since: dict[int, int] = {}  # pad -> number of the change that last set it
        self._watchdog = Watchdog(watchdog_s) if watchdog_s else None
        self._writer: threading.Thread | None = None
        self._generation = 0  # bumps on every (re)connect and loss; old writers exit

    # -- lifecycle ---------------------------------------------------------------
    @property
    def caps(self) -> Caps:
        return self.encoder.caps

    @property
    def simulator(self):
        """The simulated box behind a ``sim://`` link (it outlives reconnects), else None."""
        return self._sim_device

    def connect(self) -> Identity:
        """Open the link, identify the device, and bring it to a known, silent state."""
        with self._cond:
            if self._link_state == "connected" and self._identity is not None:
                return self._identity
        link = self._link_factory()
        self._sim_device = getattr(link, "device", self._sim_device)
        self._event(f"connecting to {link.description}")
        channel = Channel(
            link,
            self.profile,
            self.clock,
            self.traffic,
            on_message=self._device_message,
            on_lost=self._lost,
        )
        with self._cond:
            self._generation += 1
            self._channel = channel
            self._link_state = "connected"
            self._identity = None
            self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids))
            self._wanted = Wanted(
                seq=self._wanted.seq, frequency_hz=self.profile.defaults.frequency_hz
            )
            gen = self._generation
        try:
            fresh = getattr(link, "fresh", False)
            identity, view = handshake(self, self.encoder, self._view, self.anodes, fresh)
        except BaseException as e:
            self._event(f"handshake failed: {e}")
            self._shutdown("disconnected")
            raise
        with self._cond:
            self._identity = identity
            self._acks.doubt = False  # the handshake's stim off was acknowledged
            self._off_confirmed = True
            self._set_view(view)
            self._wanted.frequency_hz = view.frequency_hz
            if self._watchdog:
                self._watchdog.feed(self.clock.now())
        from psychotact.stim.writer import run_writer

        self._writer = threading.Thread(
            target=run_writer, args=(self, gen), name="stim-writer", daemon=True
        )
        self._writer.start()
        self._event(f"connected: {identity}")
        return identity

    def reconnect(self) -> Identity:
        """After a lost link: reopen and re-identify. Nothing restarts by itself."""
        self._shutdown("disconnected")
        return self.connect()

    def close(self) -> None:
        """Stop stimulation (stim off, deselect), then close the link.

        If the box never acknowledged ``stim off`` (a frozen or lost link), the stop
        reason and last error say ``MAY_BE_ON`` and :attr:`warn` says it (stderr)."""
        if self._link_state == "connected":
            with contextlib.suppress(DeviceError):
                self.emergency_stop("closing", wait=True)
        self._shutdown("closed")
        with self._cond:
            unconfirmed = not self._off_confirmed and not self._warned
            if unconfirmed:
                self._warned = True
                what = f"stim off was not acknowledged ({self.url or 'stimulator'}): {MAY_BE_ON}"
                self._stop_reason, self._last_error, self._stopped = what, what, True
        if unconfirmed:
            self._event(f"WARNING: {what}")
            with contextlib.suppress(Exception):
                self.warn(what)
        self.traffic.close()

    def __enter__(self) -> Stimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _shutdown(self, state: str) -> None:
        with self._cond:
            channel, self._channel = self._channel, None
            self._link_state = state
            self._generation += 1
            self._cond.notify_all()
        if channel is not None:
            channel.close()
        writer = self._writer
        if writer is not None and writer is not threading.current_thread():
            writer.join(timeout=2.0)

    # -- wanted state --------------------------------------------------------------
    def _drive(self, pad: int, value: float | PadDrive, width_us: int | None) -> PadDrive | None:
        prof = self.profile
        check_pad(pad, prof.pad_count)
        amp, width = (
            (value.amp_ma, value.width_us) if isinstance(value, PadDrive) else (value, width_us)
        )
        width = prof.defaults.width_us if width is None else width
        if pad in self.anodes:
            raise InputError(f"pad {pad} is an anode and cannot be driven", where=f"pad {pad}")
        check_amp(pad, amp, prof.limits, self.caps)
        check_width(width, prof.limits)
        steps = quantise_amp(amp, prof.limits)
        if steps <= 0:
            return None
        return PadDrive(amp_from_steps(steps, prof.limits), quantise_width(width, prof.limits))

    def _check_can_stimulate(self) -> None:
        if self._link_state != "connected":
            raise NotConnected(f"stimulator not connected ({self._link_state}); reconnect first")
        if self._stopped:
            raise StimulationStopped(f"stimulation stopped ({self._stop_reason}); rearm first")

    def set_active(self, pads: Mapping[int, float | PadDrive], width_us: int | None = None) -> int:
        """These pads on (mA, or PadDrive), every other pad off. Returns the state's number."""
        with self._cond:  # checked under the lock: set_caps cannot slip in between
            drives = {}
            for pad, value in pads.items():
                drive = self._drive(pad, value, width_us)
                if drive is not None:
                    drives[pad] = drive
            if drives:
                self._check_can_stimulate()
            return self._want(drives)

    def all_off(self) -> int:
        with self._cond:
            return self._want({})

    def _want(self, drives: dict[int, PadDrive], pulse_ms: float | None = None) -> int:
        w = self._wanted
        w.seq += 1
        for pad in set(w.pads) | set(drives):
            if w.pads.get(pad) != drives.get(pad):
                self._since[pad] = w.seq
        w.pads = drives
        w.pulse_seq, w.off_at = (w.seq, None) if pulse_ms is not None else (None, None)
        w.pulse_ms = pulse_ms or 0.0
        self._cond.notify_all()
        return w.seq

    def pulse(self, pad: int, amp_ma: float, width_us: int | None = None, ms: float = 500.0) -> int:
        """One pad on alone, then off ``ms`` after its last byte went out."""
        if not 1 <= ms <= 60_000:
            raise InputError(f"pulse length {ms} ms is outside 1-60000 ms", where="ms")
        with self._cond:
            drive = self._drive(pad, amp_ma, width_us)
            self._check_can_stimulate()
            return self._want({pad: drive} if drive else {}, pulse_ms=ms)

    def set_frequency(self, hz: int) -> None:
        self.encoder.frequency(hz)  # validates
        with self._cond:
            self._wanted.frequency_hz = hz
            self._cond.notify_all()

    def set_caps(self, caps: Caps) -> None:
        """New caps; wanted pads now above them are turned off (never clipped)."""
        channel = self._channel
        # Swapped only between writes: a command encoded under the old caps is never sent
        # after this returns (the writer re-checks the encoder under the same lock).
        with channel.write_lock if channel else contextlib.nullcontext(), self._cond:
            self.encoder = Encoder(self.profile, caps)
            keep = {}
            for pad, d in self._wanted.pads.items():
                try:
                    check_amp(pad, d.amp_ma, self.profile.limits, caps)
                    keep[pad] = d
                except InputError as e:
                    self._last_error = f"turned off: {e}"
            if keep != self._wanted.pads:
                self._want(keep)
        if self._sim_device is not None:
            self._sim_device.set_caps(caps)

    def set_anodes(self, anodes: tuple[int, ...]) -> None:
        """The subject's anode pads (from the Forearm); refused while any of them is on."""
        for pad in anodes:
            check_pad(pad, self.profile.pad_count)
        with self._cond:
            busy = sorted(set(anodes) & (set(self._wanted.pads) | set(self._view.active())))
            if busy:
                raise InputError(
                    f"pad {busy[0]} is stimulating; it cannot become an anode now", where="anodes"
                )
            self.anodes = tuple(sorted(anodes))

    def heartbeat(self) -> None:
        """The UI is alive (feeds the watchdog)."""
        if self._watchdog:
            with self._cond:
                self._watchdog.feed(self.clock.now())

    def rearm(self) -> None:
        """Allow stimulation again after a stop. Nothing restarts by itself.

        A stop sequence still running is waited for (never interleaved with): rearming
        takes effect only once ``stim off`` and the deselects are acknowledged.
        """
        with self._cond:
            deadline = time.monotonic() + self._stop_wait_real()
            while self._stop_pending and self._link_state == "connected":
                left = deadline - time.monotonic()
                if left <= 0:
                    raise StimulationStopped("the stop sequence is still running")
                self._cond.wait(left)
            self._check_connected()
            self._stopped, self._stop_reason = False, None
            if self._watchdog:
                self._watchdog.feed(self.clock.now())
        self._event("rearmed")

    def _check_connected(self) -> None:
        if self._link_state != "connected":
            raise NotConnected(f"stimulator not connected ({self._link_state}); reconnect first")

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """True once everything asked so far is sent and acknowledged (clock seconds)."""
        deadline = self.clock.now() + timeout_s
        with self._cond:
            while not self._idle():
                if self._link_state != "connected" or not wait_until(
                    self.clock, self._cond, deadline
                ):
                    return self._idle()
            return True

    def _idle(self) -> bool:
        w = self._wanted
        return (
            not self._stop_pending
            and self._seq_written >= w.seq
            and w.pulse_seq is None
            and w.off_at is None
            and self.planner(
                self.encoder, self._view, w.pads, self.anodes, w.frequency_hz, since=self._since
            )
            is None
        )

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]:
        """What the box confirmed it runs, oldest first: the entry in force at ``since``
        (clock time) and every later one; everything kept if ``since`` is None."""
        with self._cond:
            return list(self._acks.entries) if since is None else self._acks.since(since)

    def _set_view(self, view: DeviceView, t: float | None = None) -> None:
        """The device view changed (an acknowledged command, a stop, a loss); lock held."""
        self._view = view
        w = self._wanted
        t = self.clock.now() if t is None else t
        entry = self._acks.update(view, t, w.pads, self._since, w.seq)
        if entry is not None and self.on_acknowledged is not None:
            try:
                self.on_acknowledged(entry)
            except Exception as e:  # a listener's bug is reported, it stops nothing
                self._last_error = f"acknowledgement listener failed: {e!r}"

    @property
    def state(self) -> StimState:
        with self._cond:
            ch = self._channel
            return StimState(
                link=self._link_state,
                url=self.url,
                identity=self._identity,
                stopped=self._stopped,
                stop_reason=self._stop_reason,
                desired=dict(self._wanted.pads),
                active=self._view.active(),
                frequency_hz=self._view.frequency_hz,
                last_error=self._last_error,
                traffic_error=self.traffic.error,
                messages=tuple(self._messages),
                bytes_sent=ch.bytes_sent if ch else 0,
                commands_sent=ch.commands_sent if ch else 0,
                seq=self._wanted.seq,
                seq_written=self._seq_written,
                seq_acknowledged=self._acks.seq,
                acknowledged_known=self._acks.last.known,
            )

    # -- emergency stop ------------------------------------------------------------
    @property
    def _stop_pending(self) -> bool:
        return self._stop_requests != self._stops_done

    def _request_stop(self, reason: str) -> None:
        """Latch stopped, want nothing, and have the writer run a stop sequence (lock held)."""
        self._stop_reason = self._stop_reason if self._stop_pending else reason
        self._stopped = True
        self._stop_requests += 1
        self._want({})

    def emergency_stop(self, reason: str = "emergency stop", wait: bool = False) -> None:
        """``stim off`` now (after the byte string in flight), then deselect every velec.

        Nothing on this path writes a file before ``stim off`` is on the wire.
        """
        with self._cond:
            self._request_stop(reason)
            channel = self._channel if self._link_state == "connected" else None
        sent = False
        if channel is not None and channel.write_lock.acquire(timeout=STOP_LOCK_S):
            try:
                pending = channel.send_locked(self.encoder, self.encoder.stim_off())
                sent = True
                with self._cond:
                    self._stop_off_sent = pending
                    self._cond.notify_all()
            except DeviceError as e:
                self._note_error(f"stop: {e}")
            finally:
                channel.write_lock.release()
        self._event(f"STOP: {reason}" + ("" if sent or channel is None else " (stim off not sent)"))
        if wait and channel is not None:
            deadline = time.monotonic() + self._stop_wait_real()
            with self._cond:
                while self._stop_pending and self._link_state == "connected":
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._cond.wait(left)

    def _stop_wait_real(self) -> float:
        """Real seconds a stop sequence may take: every command of it timing out."""
        from psychotact.stim.writer import STOP_ATTEMPTS

        per_command = self.profile.link.reply_timeout_ms / 1000.0
        commands = 1 + len(self.profile.encoding.velec_ids)
        return STOP_ATTEMPTS * per_command * commands + 1.0

    # -- link plumbing -----------------------------------------------------------------
    def _live_channel(self) -> Channel:
        channel = self._channel
        if channel is None or self._link_state != "connected":
            raise NotConnected("stimulator not connected")
        return channel

    def _send(self, command: Command) -> Pending:
        return self._live_channel().send(self.encoder, command)

    def _send_planned(self, command: Command, encoder: Encoder) -> Pending | None:
        """Send a command planned with ``encoder``; None if the caps changed meanwhile."""
        channel = self._live_channel()
        with channel.write_lock:
            if self.encoder is not encoder:
                return None
            return channel.send_locked(encoder, command)

    def _expect(self, pending: Pending, expect: Expect) -> Reply:
        return self._live_channel().expect(pending, expect)

    def request(self, command: Command) -> Reply:
        """Send one command and return its reply, of any kind (the handshake's tool)."""
        return self._live_channel().request(self.encoder, command)

    def _device_message(self, text: str, is_reply: bool) -> None:
        with self._cond:
            self._messages.append(text)
            # A reply that answers nothing we asked: another program is commanding the
            # box, or replies are out of step. Either way the box may not run what we
            # think: stop, and plan from an unknown state (every slot deselected first).
            surprise = is_reply and self._identity is not None and self._link_state == "connected"
            if surprise:
                self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids))
                self._off_confirmed = False
        if surprise:
            self.emergency_stop(
                f"unexpected reply {text[:40]!r}: another program may be commanding the box,"
                " or its replies are out of step"
            )
        if self.on_message:
            try:
                self.on_message(text)
            except Exception as e:  # a listener's bug is reported, it stops nothing
                self._last_error = f"message listener failed: {e!r}"

    def _device_warning(self, text: str) -> None:
        """Something the experimenter should see that stops nothing (a refused cleanup)."""
        self._event(f"warning: {text}")
        self._device_message(f"warning: {text}", is_reply=False)

    def _lost(self, why: str) -> None:
        with self._cond:
            if self._link_state != "connected":
                return
            self._link_state = "disconnected"
            self._stopped = True
            may_be_on = "" if self._off_confirmed else f": {MAY_BE_ON}"
            self._stop_reason = f"link lost: {why}{may_be_on}"
            self._want({})
            # What the box does now is unknown: show nothing as acknowledged.
            self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids))
            self._generation += 1
            self._cond.notify_all()
            channel = self._channel
        if channel is not None:  # a half-open link may still carry this
            channel.write_raw(self.encoder.frame(self.encoder.stim_off()))
        self._event(f"link lost: {why}{may_be_on}")

    def _traffic_failed(self, message: str) -> None:
        """The traffic log lost a file: no record of what is sent, so stimulation stops."""
        self._note_error(message)
        self.emergency_stop(f"traffic log failed: {message}")

    def _writer_failed(self, error: BaseException, give_up: bool) -> None:
        """The writer thread raised: stop (stim off first), latch, report."""
        what = f"stimulator writer failed: {type(error).__name__}: {error}"
        self.emergency_stop(what)
        self._note_error(what)
        if give_up:
            self._lost(f"{what} (repeatedly)")

    def _event(self, text: str) -> None:
        self.traffic.record(EVENT, text, self.clock.now())

    def _note_error(self, text: str) -> None:
        with self._cond:
            self._last_error = text
        self._event(f"error: {text}")


def open_stimulator(
    url: str,
    profile: str | Path | DeviceProfile = "tactility64",
    caps: Caps | None = None,
    *,
    anodes: tuple[int, ...] = (),
    watchdog_s: float | None = None,
    traffic_log: Path | None = None,
    clock: Clock | None = None,
    connect: bool = True,
) -> Stimulator:
    """A driver for ``url``, connected and identified (unless ``connect=False``)."""
    prof = profile if isinstance(profile, DeviceProfile) else load_profile(profile)
    caps = caps or Caps(global_cap_ma=6.0)
    clock = clock or MonotonicClock()

    def factory() -> Link:
        if stim.simulator is not None:  # the same simulated box, a new session
            from psychotact.stim.simlink import SimLink

            return SimLink(stim.simulator, prof, clock)
        return open_link(url, prof, clock, stim.caps)

    stim = Stimulator(
        factory,
        prof,
        caps,
        url=url,
        anodes=anodes,
        watchdog_s=watchdog_s,
        traffic=TrafficLog(traffic_log),
        clock=clock,
    )
    if connect:
        try:
            stim.connect()
        except BaseException:
            stim.traffic.close()
            raise
    return stim
