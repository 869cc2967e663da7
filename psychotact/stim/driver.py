"""The stimulator driver: handshake, pad state, coalescing, replies, emergency stop.

Synchronous and thread-safe. The state shared by callers, writer and reader has one
owner, :class:`psychotact.stim.core.DriverCore`, changed only through its named
operations, under its one lock and at the time read under it
(:class:`~psychotact.stim.writer.CoreLock`); this class is the API around it: it opens
the channel and runs the writer on it (:class:`~psychotact.stim.writer.Alarms`: what
the writer may tell it). Callers set
the wanted pad state (:meth:`set_active`) from any thread; the writer
(:mod:`psychotact.stim.writer`) turns the difference between what the device is known
to run and the newest wanted state into one short command at a time
(:mod:`psychotact.stim.planner`), waits for each reply and plans again, so stale states
are never sent. :meth:`emergency_stop` writes ``stim off`` right after the byte string
in flight, ahead of anything planned.

Planned, written, acknowledged. ``set_active`` returns the wanted state's number;
``on_state_written(seq, t)`` says its last byte is on the wire (not that the box took
it). What the box *acknowledged* (``Re:[] ok`` to the command that made it) is
``state.active`` now and, with times, :meth:`Stimulator.acknowledged` /
``on_acknowledged`` (:class:`psychotact.stim.acks.Acknowledged` entries: from ``t`` on
the box runs ``pads``). Judge delivery from those, never from the plan. An
entry with ``known=False`` means the driver no longer knows what the box runs: the
link was lost, a velec command failed, or a reply answered nothing (another program
on the box, or replies out of step), which also stops stimulation.

What may be driven: the lowest cap of every live claim and none of any claim's anodes
(:meth:`Stimulator.claim`, :mod:`psychotact.stim.claims`; the caps and anodes the driver
was opened with are its own claim). :func:`claim_stimulator` claims a lender's driver (the
app's connection), or opens one of its own.

Timing: pulses, pacing and the watchdog run on ``clock`` (a session may accelerate it);
reply timeouts are real time (``profile.link.reply_timeout_ms``). On a
:class:`~psychotact.stim.clock.VirtualClock` (simulated time, ``sim://`` only) the
writer has no thread: the clock pumps it (:class:`~psychotact.stim.writer.SimulatedTime`,
chosen at connect by :func:`~psychotact.stim.writer.pace_for`), replies arrive at
simulated wire time and are read by whoever waits, and the reply timeout is on that same
simulated time.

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
import weakref
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol, TypeVar

from psychotact.errors import DeviceError, InputError
from psychotact.stim.acks import Acknowledged
from psychotact.stim.channel import Channel, NotConnected
from psychotact.stim.claims import Claim
from psychotact.stim.clock import Clock, MonotonicClock
from psychotact.stim.commands import Encoder, PadDrive
from psychotact.stim.core import MAY_BE_ON, OWN_CLAIM, DriverCore
from psychotact.stim.guarded import GuardedLink
from psychotact.stim.handshake import handshake
from psychotact.stim.heartbeat import Heartbeat
from psychotact.stim.link import Link, guarded, open_link
from psychotact.stim.planner import Planner
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import Caps
from psychotact.stim.simlink import SimLink
from psychotact.stim.simulator import SimulatedStimulator
from psychotact.stim.state import Identity, StimState, StimulationStopped
from psychotact.stim.traffic import EVENT, Opener, TrafficLog
from psychotact.stim.transport import NotSent, StoppedElsewhere
from psychotact.stim.writer import (
    Alarms,
    CoreLock,
    Pace,
    RealTime,
    Writer,
    pace_for,
    stop_wait_real,
)

__all__ = [
    "MAY_BE_ON",
    "Acknowledged",
    "NotConnected",
    "StimState",
    "StimulationStopped",
    "Stimulator",
    "open_stimulator",
    "open_stimulators",
]

STOP_LOCK_S = 2.0  # longest an emergency stop waits for the byte string in flight
T = TypeVar("T")


# Every driver of this process not yet collected: what a stop signal stops and the app's
# heartbeat feeds, whoever opened it (psychotact.tui.guard).
_OPEN: weakref.WeakSet[Stimulator] = weakref.WeakSet()
_OPEN_LOCK = threading.Lock()


def open_stimulators() -> list[Stimulator]:
    """Every driver made in this process and still referenced (thread-safe)."""
    with _OPEN_LOCK:
        return list(_OPEN)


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
        # The one owner of the state the callers, the writer and the reader share, and
        # its lock: every change of it is made under the lock, at the time read under it.
        self.core = DriverCore(profile, caps, self.clock.now(), anodes, watchdog_s)
        self._lock = CoreLock(self.core, self.clock)
        self.traffic = traffic or TrafficLog()
        self.traffic.on_error = self._traffic_failed
        self.on_message: Callable[[str], None] | None = None
        # Where a stop the box never acknowledged is said at close (stderr by default).
        self.warn: Callable[[str], None] = warn_stderr
        self._link_factory = link_factory
        self._channel: Channel | None = None
        self._sim_device: SimulatedStimulator | None = None
        # The connection's pace; between connections the core's (no wait while not connected).
        self._pace: Pace = RealTime(self._lock)
        # The guardian's heartbeat, on a link through it (None: the core's watchdog only).
        self._beat: Callable[[], None] | None = None
        # A process without a UI loop beats from a thread (open_stimulator(beat_thread=)).
        self._beat_thread: Heartbeat | None = None
        with _OPEN_LOCK:
            _OPEN.add(self)

    # -- what the core owns, as the driver's API ----------------------------------------
    @property
    def caps(self) -> Caps:
        return self.core.caps

    @property
    def encoder(self) -> Encoder:
        return self.core.encoder

    @property
    def anodes(self) -> tuple[int, ...]:
        return self.core.anodes

    @property
    def planner(self) -> Planner:
        return self.core.planner

    @planner.setter
    def planner(self, planner: Planner) -> None:
        self.core.planner = planner

    @property
    def on_state_written(self) -> Callable[[int, float], None] | None:
        """Called (on the writer, the driver's lock held: never call the driver from it)
        once a state's last byte is on the wire."""
        return self.core.on_state_written

    @on_state_written.setter
    def on_state_written(self, hook: Callable[[int, float], None] | None) -> None:
        self.core.on_state_written = hook

    @property
    def on_acknowledged(self) -> Callable[[Acknowledged], None] | None:
        """Called (like on_state_written) on every change the box acknowledged."""
        return self.core.on_acknowledged

    @on_acknowledged.setter
    def on_acknowledged(self, hook: Callable[[Acknowledged], None] | None) -> None:
        self.core.on_acknowledged = hook

    # -- lifecycle ---------------------------------------------------------------
    @property
    def simulator(self) -> SimulatedStimulator | None:
        """The simulated box behind a ``sim://`` link (it outlives reconnects), else None."""
        return self._sim_device

    @property
    def link(self) -> Link | None:
        """The open link (None when closed): benches read a simulated link's wire record."""
        channel = self._channel
        return channel.link if channel is not None else None

    def connect(self) -> Identity:
        """Open the link, identify the device, and bring it to a known, silent state."""
        identity = self._lock.read(DriverCore.identity)
        if identity is not None:
            return identity
        link = self._link_factory()
        self._sim_device = link.device or self._sim_device
        try:  # how the writer runs, who reads the link, how callers wait: asked only here
            pace = pace_for(self._lock, link, self.url or "stimulator")
        except InputError:
            link.close()
            raise
        self._event(f"connecting to {link.description}")
        channel = Channel(
            link,
            self.profile,
            self.clock,
            self.traffic,
            on_message=self._device_message,
            on_lost=self._lost,
            on_stopped=self._stopped_elsewhere,
            reading=pace,
        )
        self._channel = channel
        self._pace = pace
        self._beat = link.heartbeat if isinstance(link, GuardedLink) else None
        with self._lock as now:
            gen = self.core.begin_connection(now)
        try:
            identity, view = handshake(
                lambda command: channel.request(self.encoder, command),
                lambda s: self.clock.advance_to(self.clock.now() + s),
                self.encoder,
                self._lock.read(DriverCore.view),
                self.anodes,
                link.fresh,
                warn=self._device_warning,
            )
        except BaseException as e:
            self._event(f"handshake failed: {e}")
            self._shutdown("disconnected")
            raise
        with self._lock as now:
            self.core.identified(identity, view, now)  # the watchdog counts from here ...
        self._beat_guardian()
        alarms = Alarms(
            self.emergency_stop, self._lost, self._event, self._note_error, self._device_warning
        )
        pace.start(Writer(self._lock, channel, alarms, gen, pace))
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
        if self.core.connected:
            with self._lock:
                self.core.begin_close()
            with contextlib.suppress(DeviceError):
                self.emergency_stop("closing", wait=True)
        self._shutdown("closed")
        with self._lock:
            what = self.core.unconfirmed_off(self.url or "stimulator")
        if what is not None:
            self._event(f"WARNING: {what}")
            with contextlib.suppress(Exception):
                self.warn(what)
        beating, self._beat_thread = self._beat_thread, None
        if beating is not None:  # last: the watchdog watched the stop sequence too
            beating.close()
        self.traffic.close()

    def __enter__(self) -> Stimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _shutdown(self, state: str) -> None:
        channel, self._channel = self._channel, None
        self._beat = None
        with self._lock:
            self.core.end_connection(state)
        if channel is not None:
            channel.close()  # first: it wakes a writer waiting for a reply
        self._pace.end()
        self._pace = RealTime(self._lock)

    # -- wanted state --------------------------------------------------------------
    def set_active(self, pads: Mapping[int, float | PadDrive], width_us: int | None = None) -> int:
        """These pads on (mA, or PadDrive), every other pad off. Returns the state's number."""
        with self._lock as now:
            return self.core.set_active(pads, width_us, now)

    def all_off(self) -> int:
        with self._lock as now:
            return self.core.want({}, now)

    def pulse(self, pad: int, amp_ma: float, width_us: int | None = None, ms: float = 500.0) -> int:
        """One pad on alone, then off ``ms`` after its last byte went out."""
        if not 1 <= ms <= 60_000:
            raise InputError(f"pulse length {ms} ms is outside 1-60000 ms", where="ms")
        with self._lock as now:
            return self.core.pulse(pad, amp_ma, width_us, ms, now)

    def set_frequency(self, hz: int) -> None:
        self.encoder.frequency(hz)  # validates
        with self._lock:
            self.core.set_frequency(hz)

    # -- claims: what may be driven (psychotact.stim.claims) ------------------------------
    def claim(
        self, caps: Caps, anodes: tuple[int, ...] = (), what: str = "a claim"
    ) -> Claim[Stimulator]:
        """Drive nothing above ``caps`` and no pad of ``anodes`` until the claim is
        released, whatever other claims allow. Wanted pads it forbids are turned off; once
        this returns the box runs none of them (or the emergency stop is on its way)."""
        key, running = self._claims_changed(lambda now: self.core.claim(caps, anodes, now))
        self._event(
            f"{what} claims: global cap {caps.global_cap_ma:g} mA, "
            f"{len(caps.pad_caps_ma)} pad caps, anodes {list(anodes)}"
        )
        self._wait_allowed(running, what)
        return Claim(self, key, what)

    def change_claim(
        self, key: int, caps: Caps | None = None, anodes: tuple[int, ...] | None = None
    ) -> None:
        """New caps or anodes for a live claim (a discomfort lowers a pad's), as :meth:`claim`."""
        running = self._claims_changed(lambda now: self.core.change_claim(key, caps, anodes, now))
        self._wait_allowed(running, "a claim's new caps")

    def drop_claim(self, key: int) -> None:
        self._claims_changed(lambda now: self.core.drop_claim(key, now))

    def set_caps(self, caps: Caps) -> None:
        """The driver's own caps (a claim among the others: the lowest cap wins)."""
        self.change_claim(OWN_CLAIM, caps=caps)

    def set_anodes(self, anodes: tuple[int, ...]) -> None:
        """The driver's own anode pads (a claim among the others: every one's are refused)."""
        self.change_claim(OWN_CLAIM, anodes=anodes)

    def _claims_changed(self, change: Callable[[float], T]) -> T:
        channel = self._channel
        # Swapped only between writes: a command encoded under the old caps is never sent
        # after this returns (the writer re-checks the encoder under the same lock).
        with channel.write_lock if channel else contextlib.nullcontext(), self._lock as now:
            out = change(now)
        if self._sim_device is not None:
            self._sim_device.set_caps(self.core.caps)
        return out

    def _wait_allowed(self, running: frozenset[int], what: str) -> None:
        """Until the box runs none of ``running`` (turned off): else the emergency stop."""
        core = self.core
        if not running or not core.connected:
            return
        wait_s = 2 * core.profile.link.reply_timeout_ms / 1000.0
        lock = self._lock
        if not self._pace.wait(lambda: not lock.read(DriverCore.forbidden_running), wait_s):
            self.emergency_stop(f"{what}: pads {sorted(running)} not confirmed off")

    def heartbeat(self) -> None:
        """The app is alive: feeds the watchdog, the guardian's on a link through it (no
        I/O on the caller's thread: safe on the UI loop), else the driver's own."""
        with self._lock as now:
            self.core.feed_watchdog(now)
        self._beat_guardian()

    def beat_on_a_thread(self) -> None:
        """Beat from a thread of the driver's own from now until :meth:`close` (after its
        stop sequence): for a process with no UI loop to beat from (a headless session,
        ``stim``, a headless calibration). Such a beat proves the process runs, so the
        watchdog stops the box when it is stopped, frozen or killed."""
        if self._beat_thread is None:
            self._beat_thread = Heartbeat(self.heartbeat)

    def _beat_guardian(self) -> None:
        beat = self._beat
        if beat is not None:
            beat()

    def rearm(self) -> None:
        """Allow stimulation again after a stop. Nothing restarts by itself.

        A stop sequence still running is waited for (never interleaved with): rearming
        takes effect only once ``stim off`` and the deselects are acknowledged. A stop
        that latches while this waits stands (:class:`StimulationStopped`).
        """
        latches = self.core.latches
        self._wait_stop_done()
        with self._lock as now:
            self.core.rearm(latches, now)  # ... and from a rearm, as from a heartbeat
        self._beat_guardian()
        self._event("rearmed")

    def wait_stopped(self, real_s: float) -> bool:
        """Until the stop sequence under way is done (its ``stim off`` and deselects
        answered, so every reply the box sent before them is in the acknowledgement log),
        at most ``real_s`` real seconds; True once done. It never sends: the stop is already
        on the wire. On simulated time the driver is its caller's to pump: only looked at."""
        core = self.core
        real_s = min(real_s, stop_wait_real(core))
        return self._pace.wait_elsewhere(lambda: not core.stop_pending, real_s)

    def _wait_stop_done(self) -> None:
        core = self.core
        self._pace.wait(lambda: not core.stop_pending, stop_wait_real(core))

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """True once everything asked so far is sent and acknowledged (clock seconds)."""
        lock = self._lock
        return self._pace.wait(lambda: lock.read(DriverCore.idle), self.clock.real(timeout_s))

    @property
    def acknowledged_within_s(self) -> float:
        """Real seconds within which the box acknowledges everything asked so far, or the
        link counts as lost: each command of a state (its velecs' definitions, then ``stim
        on``) answered within the reply timeout, else stimulation stops, and the stop
        sequence it starts is lost after its own bound (``stop_wait_real``)."""
        link = self.profile.link
        per_command = link.reply_timeout_ms / 1000.0
        commands = 1 + len(self.profile.encoding.velec_ids)
        return per_command * commands + stop_wait_real(self.core)

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]:
        """What the box confirmed it runs, oldest first: the entry in force at ``since``
        (clock time) and every later one; everything kept if ``since`` is None."""
        return self._lock.read(lambda core: core.acknowledged(since))

    @property
    def state(self) -> StimState:
        ch = self._channel
        sent = (ch.bytes_sent, ch.commands_sent) if ch else (0, 0)
        error = self.traffic.error
        return self._lock.read(lambda core: core.snapshot(self.url, error, sent))

    # -- emergency stop ------------------------------------------------------------
    def emergency_stop(self, reason: str = "emergency stop", wait: bool = False) -> None:
        """``stim off`` now (after the byte string in flight), then deselect every velec.

        Nothing on this path writes a file before ``stim off`` is on the wire.
        """
        with self._lock as now:
            connected = self.core.begin_stop(reason, now)
        channel = self._channel if connected else None
        sent = channel is not None and self._send_stim_off(channel)
        self._event(f"STOP: {reason}" + ("" if sent or channel is None else " (stim off not sent)"))
        if wait and channel is not None:
            self._wait_stop_done()

    def _send_stim_off(self, channel: Channel, first: Callable[[], None] | None = None) -> bool:
        """``stim off`` after the byte string in flight (``first`` under the same lock)."""
        if not channel.write_lock.acquire(timeout=STOP_LOCK_S):
            return False
        try:
            if first is not None:
                first()
            pending = channel.send_locked(self.encoder, self.encoder.stim_off())
            with self._lock:
                self.core.stop_off_sent(pending)
            return True
        except DeviceError as e:
            self._note_error(f"stop: {e}")
            return False
        finally:
            channel.write_lock.release()

    def _stopped_elsewhere(self, stop: StoppedElsewhere) -> None:
        """The guardian stopped the box (no heartbeat): latched like any stop, the box's
        acknowledgement of it in the record, then this driver's own stop sequence.

        Every command written before the latch that the guardian had not sent by then it
        dropped: their replies never come (they fail at once, as not sent). After the
        latch, under the write lock, the guardian forwards again: nothing a stopped driver
        sends can stimulate."""
        off_at = None if stop.off_at is None else self._clock_at(stop.off_at)
        with self._lock as now:
            self.core.stopped_elsewhere(stop.reason, off_at, stop.deselected, now)
        confirmed = "" if off_at is not None else f" (stim off not acknowledged: {MAY_BE_ON})"
        self._event(f"STOP: {stop.reason}{confirmed}")
        channel = self._channel
        if channel is None:
            return

        def resume() -> None:
            channel.fail_outstanding(NotSent(f"not sent: {stop.reason}"))
            stop.resume()

        self._send_stim_off(channel, first=resume)

    def _clock_at(self, monotonic_t: float) -> float:
        """A ``time.monotonic()`` reading (the guardian's) as this driver's clock time."""
        ago = max(0.0, time.monotonic() - monotonic_t)
        return self.clock.now() - ago / (self.clock.real(1.0) or 1.0)

    # -- what the channel and the writer tell the driver ---------------------------------
    def _device_message(self, text: str, is_reply: bool) -> None:
        with self._lock as now:
            reason = self.core.message(text, is_reply, now)
        if reason is not None:
            self.emergency_stop(reason)
        if self.on_message:
            try:
                self.on_message(text)
            except Exception as e:  # a listener's bug is reported, it stops nothing
                with self._lock:
                    self.core.note_error(f"message listener failed: {e!r}")

    def _device_warning(self, text: str) -> None:
        """Something the experimenter should see that stops nothing (a refused cleanup)."""
        self._event(f"warning: {text}")
        self._device_message(f"warning: {text}", is_reply=False)

    def _lost(self, why: str) -> None:
        """The link is gone (the channel says so, or the writer gives up on it)."""
        with self._lock as now:
            what = self.core.lose(why, now)
        if what is None:
            return
        channel = self._channel
        if channel is not None:  # a half-open link may still carry this
            channel.write_raw(self.encoder.frame(self.encoder.stim_off()))
        self._event(what)

    def _traffic_failed(self, message: str) -> None:
        """The traffic log lost a file: no record of what is sent, so stimulation stops."""
        self._note_error(message)
        self.emergency_stop(f"traffic log failed: {message}")

    def _event(self, text: str) -> None:
        self.traffic.record(EVENT, text, self.clock.now())

    def _note_error(self, text: str) -> None:
        with self._lock:
            self.core.note_error(text)
        self._event(f"error: {text}")


def open_stimulator(
    url: str,
    profile: str | Path | DeviceProfile = "tactility64",
    caps: Caps | None = None,
    *,
    anodes: tuple[int, ...] = (),
    watchdog_s: float | None = None,
    traffic_log: Path | None = None,
    traffic_opener: Opener | None = None,
    clock: Clock | None = None,
    connect: bool = True,
    guardian: bool = True,
    beat_thread: bool = False,
) -> Stimulator:
    """A driver for ``url``, connected and identified (unless ``connect=False``).

    ``watchdog_s`` (clock seconds): stimulation stops when :meth:`Stimulator.heartbeat`
    has not been called for that long. On a real link (:func:`psychotact.stim.link.guarded`)
    the guardian process watches it, so a frozen or killed app is stopped too; on
    ``sim://`` and BLE, the driver's writer. ``guardian=False``: a real link opened in this
    process, the watchdog in the driver (the link benchmark's baseline). ``beat_thread``:
    the process has no UI loop to call :meth:`Stimulator.heartbeat`, so a thread of the
    driver beats from the end of the handshake to :meth:`Stimulator.close`
    (:meth:`Stimulator.beat_on_a_thread`). ``traffic_opener``: how ``traffic_log`` is
    opened (a session's recorder, which refuses once the session's files are closed)."""
    prof = profile if isinstance(profile, DeviceProfile) else load_profile(profile)
    caps = caps or Caps(global_cap_ma=6.0)
    clock = clock or MonotonicClock()
    through_guardian = guardian and guarded(url)
    guardian_watchdog_s = clock.real(watchdog_s) if watchdog_s and through_guardian else None

    def factory() -> Link:
        if stim.simulator is not None:  # the same simulated box, a new session
            return SimLink(stim.simulator, prof, clock)
        return open_link(
            url, prof, clock, stim.caps, watchdog_s=guardian_watchdog_s, guardian=guardian
        )

    stim = Stimulator(
        factory,
        prof,
        caps,
        url=url,
        anodes=anodes,
        watchdog_s=None if through_guardian else watchdog_s,
        traffic=TrafficLog(traffic_log, opener=traffic_opener),
        clock=clock,
    )
    if connect:
        try:
            stim.connect()
        except BaseException:
            stim.traffic.close()
            raise
    if beat_thread:
        stim.beat_on_a_thread()
    return stim


WAIT_S = 15.0  # longest a claim waits for a lender's connection


class Lender(Protocol):
    """What claiming needs of the app's shared connection."""

    url: str
    error: str | None

    def wait(self, timeout_s: float = ...) -> Stimulator | None: ...


def claim_stimulator(
    lender: Lender | None,
    caps: Caps,
    anodes: tuple[int, ...],
    *,
    url: str,
    profile: str | Path | DeviceProfile,
    what: str = "a claim",
    wait_s: float = WAIT_S,
    **open_options: Any,
) -> Claim[Stimulator]:
    """A claim of ``caps`` and ``anodes`` on ``lender``'s driver (waited for), or, with no
    lender, on a driver of one's own for ``url`` (``open_options`` go to
    :func:`open_stimulator`), which releasing the claim closes."""
    if lender is None:
        stim = open_stimulator(url, profile, caps, anodes=anodes, **open_options)
        return Claim(stim, OWN_CLAIM, what, owned=True)
    found = lender.wait(wait_s)
    if found is None:
        raise DeviceError(lender.error or "the stimulator did not connect")
    return found.claim(caps, anodes, what)
