"""The stimulator driver: handshake, pad state, coalescing, replies, emergency stop.

Synchronous and thread-safe. Callers set the wanted pad state (:meth:`set_active`)
from any thread; a writer thread turns the difference between what the device is
known to run and the newest wanted state into one short command at a time
(:mod:`psychotact.stim.planner`), waits for each reply, and plans again, so stale
states are never sent. A reader thread splits lines and hands replies to the
commands waiting for them. :meth:`emergency_stop` writes ``stim off`` right after
the byte string in flight, ahead of anything planned.
"""

from __future__ import annotations

import contextlib
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from psychotact.errors import DeviceError, InputError
from psychotact.stim.clock import Clock, MonotonicClock, wait_until
from psychotact.stim.commands import (
    Command,
    Encoder,
    Expect,
    PadDrive,
    Reply,
    parse_line,
)
from psychotact.stim.handshake import Identity, handshake
from psychotact.stim.link import Link, LinkLost, open_link
from psychotact.stim.numbers import amp_from_steps, quantise_amp, quantise_width
from psychotact.stim.planner import DeviceView, Step, next_step
from psychotact.stim.profile import DeviceProfile, load_profile
from psychotact.stim.replies import Pending, ReplyMatcher
from psychotact.stim.safety import Caps, Watchdog, check_amp, check_pad, check_width
from psychotact.stim.traffic import EVENT, RECEIVED, SENT, TrafficLog

IDLE_WAKE_S = 0.05  # real seconds between writer checks (watchdog, pulse end)
STOP_LOCK_S = 2.0  # longest an emergency stop waits for the byte string in flight


class StimulationStopped(DeviceError):
    """Stimulation is latched off (emergency stop, watchdog, error) until ``rearm()``."""


class NotConnected(DeviceError):
    """The link is down or closed; ``reconnect()`` first."""


@dataclass(frozen=True)
class StimState:
    link: str  # "connected" | "disconnected" | "closed"
    url: str
    identity: Identity | None
    stopped: bool
    stop_reason: str | None
    desired: Mapping[int, PadDrive]
    active: Mapping[int, PadDrive]
    frequency_hz: int | None
    last_error: str | None
    messages: tuple[str, ...] = ()
    bytes_sent: int = 0
    commands_sent: int = 0
    seq: int = 0
    seq_written: int = 0

    @property
    def stimulating(self) -> bool:
        return bool(self.active)


@dataclass
class _Wanted:
    pads: dict[int, PadDrive] = field(default_factory=dict)
    seq: int = 0
    frequency_hz: int | None = None
    pulse_seq: int | None = None  # the pulse state's seq, until its off is scheduled
    pulse_ms: float = 0.0
    off_at: float | None = None  # clock time the pulse ends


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
        self.anodes = tuple(sorted(anodes))
        self.traffic = traffic or TrafficLog()
        self.encoder = Encoder(profile, caps)
        self.on_state_written: Callable[[int, float], None] | None = None
        self.on_message: Callable[[str], None] | None = None
        self._link_factory = link_factory
        self._link: Link | None = None
        self._sim_device = None
        self._cond = threading.Condition()
        self._write_lock = threading.Lock()
        self._matcher = ReplyMatcher(profile.encoding.message_ids)
        self._wanted = _Wanted()
        self._view = DeviceView.unknown(profile.encoding.velec_ids)
        self._link_state = "closed"
        self._identity: Identity | None = None
        self._stopped = False
        self._stop_reason: str | None = None
        self._stop_requests = 0  # emergency stops asked for ...
        self._stops_done = 0  # ... and the count the last finished stop sequence covered
        self._stop_off_sent: Pending | None = None
        self._stop_done = threading.Event()
        self._last_error: str | None = None
        self._messages: deque[str] = deque(maxlen=50)
        self._bytes_sent = self._commands_sent = 0
        self._seq_written = 0
        self._last_reply_at = 0.0
        self._watchdog = Watchdog(watchdog_s) if watchdog_s else None
        self._threads: list[threading.Thread] = []
        self._generation = 0  # bumps on every (re)connect; old threads notice and exit
        for pad in self.anodes:
            check_pad(pad, profile.pad_count)

    # -- lifecycle ---------------------------------------------------------------
    @property
    def caps(self) -> Caps:
        return self.encoder.caps

    @property
    def simulator(self):
        """The simulated box behind a ``sim://`` link (it outlives reconnects), else None."""
        return self._sim_device

    @property
    def link(self) -> Link | None:
        return self._link

    def connect(self) -> Identity:
        """Open the link, identify the device, and bring it to a known, silent state."""
        with self._cond:
            if self._link_state == "connected":
                assert self._identity is not None
                return self._identity
        link = self._link_factory()
        with self._cond:
            self._generation += 1
            self._link = link
            self._link_state = "connected"
            self._view = DeviceView.unknown(self.profile.encoding.velec_ids)
            self._wanted = _Wanted(frequency_hz=self.profile.defaults.frequency_hz)
            gen = self._generation
        self._event(f"connecting to {link.description}")
        self._start_thread(self._read_loop, gen, "stim-reader")
        try:
            identity, view = handshake(self, self.encoder, self._view, self.anodes)
        except BaseException as e:
            self._event(f"handshake failed: {e}")
            self._shutdown_link("handshake failed")
            raise
        with self._cond:
            self._identity, self._view = identity, view
            self._wanted.frequency_hz = view.frequency_hz
            if self._watchdog:
                self._watchdog.feed(self.clock.now())
        self._start_thread(self._write_loop, gen, "stim-writer")
        self._event(f"connected: {identity}")
        return identity

    def reconnect(self) -> Identity:
        """After a lost link: reopen and re-identify. Nothing restarts by itself."""
        self._shutdown_link("reconnect")
        return self.connect()

    def close(self) -> None:
        """Stop stimulation (stim off, deselect), then close the link."""
        if self._link_state == "connected":
            with contextlib.suppress(DeviceError):
                self.emergency_stop("closing", wait=True)
        self._shutdown_link("closed")
        self.traffic.close()

    def __enter__(self) -> Stimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start_thread(self, target: Callable[[int], None], gen: int, name: str) -> None:
        t = threading.Thread(target=target, args=(gen,), name=name, daemon=True)
        self._threads.append(t)
        t.start()

    def _shutdown_link(self, why: str) -> None:
        with self._cond:
            link, self._link = self._link, None
            if self._link_state == "connected":
                self._link_state = "closed" if why == "closed" else "disconnected"
            self._generation += 1
            self._cond.notify_all()
        self._matcher.fail_all(NotConnected(f"stimulator link {why}"))
        if link is not None:
            link.close()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._threads = [t for t in self._threads if t.is_alive()]

    # -- wanted state --------------------------------------------------------------
    def _drive(self, pad: int, value: float | PadDrive, width_us: int | None) -> PadDrive | None:
        prof = self.profile
        check_pad(pad, prof.pad_count)
        amp, width = (value.amp_ma, value.width_us) if isinstance(value, PadDrive) else (value, width_us)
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
        drives = {}
        for pad, value in pads.items():
            drive = self._drive(pad, value, width_us)
            if drive is not None:
                drives[pad] = drive
        with self._cond:
            if drives:
                self._check_can_stimulate()
            return self._want(drives)

    def all_off(self) -> int:
        with self._cond:
            return self._want({})

    def _want(self, drives: dict[int, PadDrive], pulse_ms: float | None = None) -> int:
        w = self._wanted
        w.pads = drives
        w.seq += 1
        w.pulse_seq, w.off_at = (w.seq, None) if pulse_ms is not None else (None, None)
        w.pulse_ms = pulse_ms or 0.0
        self._cond.notify_all()
        return w.seq

    def pulse(self, pad: int, amp_ma: float, width_us: int | None = None, ms: float = 500.0) -> int:
        """One pad on alone, then off ``ms`` after its last byte went out."""
        if not 1 <= ms <= 60_000:
            raise InputError(f"pulse length {ms} ms is outside 1-60000 ms", where="ms")
        drive = self._drive(pad, amp_ma, width_us)
        with self._cond:
            self._check_can_stimulate()
            return self._want({pad: drive} if drive else {}, pulse_ms=ms)

    def set_frequency(self, hz: int) -> None:
        self.encoder.frequency(hz)  # validates
        with self._cond:
            self._wanted.frequency_hz = hz
            self._cond.notify_all()

    def set_caps(self, caps: Caps) -> None:
        """New caps; wanted pads now above them are turned off (never clipped)."""
        with self._cond:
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
        device = self.simulator
        if device is not None:
            device.set_caps(caps)

    def heartbeat(self) -> None:
        if self._watchdog:
            with self._cond:
                self._watchdog.feed(self.clock.now())

    def rearm(self) -> None:
        with self._cond:
            if self._stop_pending:
                raise StimulationStopped("the stop sequence is still running")
            self._stopped, self._stop_reason = False, None
            if self._watchdog:
                self._watchdog.feed(self.clock.now())
        self._event("rearmed")

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """True once everything asked so far is sent and acknowledged (clock seconds)."""
        deadline = self.clock.now() + timeout_s
        with self._cond:
            while not self._idle():
                if self._link_state != "connected" or not wait_until(self.clock, self._cond, deadline):
                    return self._idle()
            return True

    def _idle(self) -> bool:
        w = self._wanted
        return (
            not self._stop_pending
            and self._seq_written >= w.seq
            and w.pulse_seq is None
            and w.off_at is None
            and next_step(self.encoder, self._view, w.pads, self.anodes, w.frequency_hz) is None
        )

    @property
    def state(self) -> StimState:
        with self._cond:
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
                messages=tuple(self._messages),
                bytes_sent=self._bytes_sent,
                commands_sent=self._commands_sent,
                seq=self._wanted.seq,
                seq_written=self._seq_written,
            )

    # -- emergency stop ------------------------------------------------------------
    def emergency_stop(self, reason: str = "emergency stop", wait: bool = False) -> None:
        """``stim off`` now (after the byte string in flight), then deselect every velec."""
        with self._cond:
            self._stop_reason = self._stop_reason if self._stop_pending else reason
            self._stopped = True
            self._stop_requests += 1
            self._stop_done.clear()
            self._want({})
            connected = self._link_state == "connected"
        self._event(f"STOP: {reason}")
        if connected and self._write_lock.acquire(timeout=STOP_LOCK_S):
            try:
                pending = self._send_locked(self.encoder.stim_off())
                with self._cond:
                    self._stop_off_sent = pending
                    self._cond.notify_all()
            except DeviceError as e:
                self._note_error(f"stop: {e}")
            finally:
                self._write_lock.release()
        if wait and connected:
            self._stop_done.wait(self.clock.real(self._reply_timeout() * 3 + 1.0))

    def _stop_sequence(self) -> None:
        """Run by the writer: confirm stim off, then deselect all our velecs."""
        with self._cond:
            pending, self._stop_off_sent = self._stop_off_sent, None
            covers = self._stop_requests
        try:
            if pending is None:
                pending = self._send(self.encoder.stim_off())
            self._expect(pending, Expect.OK)
            with self._cond:
                self._view = DeviceView(self._view.slots, False, self._view.frequency_hz)
            for vid in self.profile.encoding.velec_ids:
                step = Step(self.encoder.deselect(vid), self._view)
                self._expect(self._send(step.command), Expect.OK)
                with self._cond:
                    slot = self._view.slots[vid]
                    self._view = self._view.with_slot(vid, type(slot)(False, slot.drives, slot.unknown))
        finally:
            with self._cond:
                self._stops_done = covers
                if not self._stop_pending:
                    self._stop_done.set()
                self._cond.notify_all()

    @property
    def _stop_pending(self) -> bool:
        return self._stop_requests != self._stops_done

    # -- sending and replies -----------------------------------------------------------
    def _reply_timeout(self) -> float:
        return self.profile.link.reply_timeout_ms / 1000.0

    def _send(self, command: Command) -> Pending:
        with self._write_lock:
            return self._send_locked(command)

    def _send_locked(self, command: Command) -> Pending:
        link = self._link
        if link is None or self._link_state != "connected":
            raise NotConnected("stimulator not connected")
        msg_id = self._matcher.new_id()
        data = self.encoder.frame(command, msg_id)
        pending = Pending(command, msg_id, self.clock.now())
        self._matcher.add(pending)
        self.traffic.record(SENT, data.decode("ascii"), self.clock.now())
        try:
            link.write(data)
        except LinkLost as e:
            self._lost(str(e))
            raise
        with self._cond:
            self._bytes_sent += len(data)
            self._commands_sent += 1
        return pending

    def request(self, command: Command) -> Reply:
        """Send one command and return its reply (any kind); used by the handshake."""
        pending = self._send(command)
        try:
            return pending.wait(self.clock.real(self._reply_timeout()))
        except DeviceError:
            self._matcher.forget(pending)
            raise

    def _expect(self, pending: Pending, expect: Expect) -> Reply:
        try:
            reply = pending.wait(self.clock.real(self._reply_timeout()))
        except DeviceError:
            self._matcher.forget(pending)
            raise
        with self._cond:
            self._last_reply_at = self.clock.now()
        if not reply.answers(expect):
            raise DeviceError(
                f"stimulator answered {pending.command.line[:40]!r} with {reply.text!r}"
            )
        return reply

    def _read_loop(self, gen: int) -> None:
        buf = b""
        while gen == self._generation:
            link = self._link
            if link is None:
                return
            try:
                chunk = link.read(IDLE_WAKE_S)
            except LinkLost as e:
                if gen == self._generation:
                    self._lost(str(e))
                return
            if not chunk:
                continue
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for raw in lines:
                text = raw.decode("ascii", "replace").strip("\r")
                if text.strip():
                    self._on_line(text)

    def _on_line(self, text: str) -> None:
        self.traffic.record(RECEIVED, text, self.clock.now())
        reply = parse_line(text, self.profile)
        pending = self._matcher.match(reply) if reply.is_reply else None
        if pending is not None:
            pending.resolve(reply)
            return
        what = "unexpected reply" if reply.is_reply else "device message"
        with self._cond:
            self._messages.append(text)
        self._event(f"{what}: {text}")
        if self.on_message:
            self.on_message(text)

    def _lost(self, why: str) -> None:
        with self._cond:
            if self._link_state != "connected":
                return
            self._link_state = "disconnected"
            self._stopped = True
            self._stop_reason = f"link lost: {why}"
            self._want({})
            self._generation += 1
            self._cond.notify_all()
        self._event(f"link lost: {why}")
        self._matcher.fail_all(NotConnected(f"stimulator link lost: {why}"))
        link = self._link
        if link is not None:  # a half-open link may still carry this
            with contextlib.suppress(Exception):  # the link is gone; nothing more to do
                link.write(self.encoder.frame(self.encoder.stim_off()))

    def _event(self, text: str) -> None:
        self.traffic.record(EVENT, text, self.clock.now())

    def _note_error(self, text: str) -> None:
        with self._cond:
            self._last_error = text
        self._event(f"error: {text}")

    # -- the writer ----------------------------------------------------------------
    def _write_loop(self, gen: int) -> None:
        from psychotact.stim.writer import run_writer

        run_writer(self, gen)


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
    first = open_link(url, prof, clock, caps)

    def factory() -> Link:
        nonlocal first
        if first is not None:
            link, first = first, None
            return link
        device = stim.simulator
        if device is not None:  # the same simulated box, a new session
            from psychotact.stim.simlink import SimLink

            return SimLink(device, prof, clock)
        return open_link(url, prof, clock, stim.caps)

    stim = Stimulator(
        factory, prof, caps, url=url, anodes=anodes, watchdog_s=watchdog_s,
        traffic=TrafficLog(traffic_log), clock=clock,
    )
    stim._sim_device = getattr(first, "device", None)
    if connect:
        stim.connect()
    return stim
