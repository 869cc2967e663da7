"""The driver's state: one owner, named operations, no I/O, no lock, no clock.

Everything the callers, the writer and the reader share lives here: the wanted pad
state, what the box is known to run (the view and its acknowledgement record), what is
written, the stop latch and its sequence, and the live claims (what may be driven: the
lowest cap of all, every one's anodes). Nothing else touches it: callers want states
(:meth:`DriverCore.want`), the writer asks for its next action at a clock time
(:meth:`next_action`; when idle, it waits until :meth:`next_deadline` or a new input),
reports it written (:meth:`mark_written`) and acknowledged (:meth:`commit`), and runs
stops (:meth:`begin_stop` ... :meth:`finish_stop`).
Events in, each with the clock time it happens at (``now``), commands out: it reads no
clock and takes no lock. Whoever drives it holds its lock and reads the time under it
(:class:`psychotact.stim.writer.CoreLock`: the driver's callers, the writer, the reader),
so the acknowledgement record's times follow the order of the changes; :attr:`changes`
counts the inputs, for the lock to wake its waiters. Its property test drives it with no
link, no thread and no lock (``tests/stim/test_driver_core.py``).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from psychotact.errors import InputError
from psychotact.stim.acks import AckLog, Acknowledged
from psychotact.stim.commands import Encoder, PadDrive
from psychotact.stim.numbers import amp_from_steps, quantise_amp, quantise_width
from psychotact.stim.planner import (
    DeviceView,
    Planner,
    Slot,
    Step,
    next_step,
    settled_upto,
    tidy_step,
)
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.safety import Caps, Watchdog, check_amp, check_pad, check_width
from psychotact.stim.state import Identity, NotConnected, StimState, StimulationStopped, Wanted
from psychotact.stim.steps import (
    OUT_OF_STEP_QUIET_S,
    TIDY_AFTER_S,
    Action,
    StopJob,
    marked_unknown,
    may_stimulate,
)

MAY_BE_ON = "the box may still be stimulating: switch it off"
OWN_CLAIM = 0  # the driver's own caps and anodes, as a claim among the others
__all__ = ["MAY_BE_ON", "TIDY_AFTER_S", "Action", "DriverCore", "StopJob", "may_stimulate"]


class DriverCore:
    def __init__(
        self,
        profile: DeviceProfile,
        caps: Caps,
        now: float,
        anodes: tuple[int, ...] = (),
        watchdog_s: float | None = None,
    ) -> None:
        for pad in anodes:
            check_pad(pad, profile.pad_count)
        self.profile = profile
        # What may be driven: the lowest cap of every live claim, no pad of any claim's
        # anodes (psychotact.stim.claims). The driver's own (what it was opened with,
        # set_caps / set_anodes) is one claim among them, the one under OWN_CLAIM.
        self._claims: dict[int, tuple[Caps, frozenset[int]]] = {
            OWN_CLAIM: (caps, frozenset(anodes))
        }
        self._claim_keys = itertools.count(OWN_CLAIM + 1)
        self.anodes = tuple(sorted(anodes))
        self.encoder = Encoder(profile, caps)
        # How a wanted state becomes commands; the link benchmark swaps in naive_step.
        self.planner: Planner = next_step
        # Called with the lock held (on the writer): never call the driver from them.
        self.on_state_written: Callable[[int, float], None] | None = None
        self.on_acknowledged: Callable[[Acknowledged], None] | None = None
        self._wanted = Wanted()
        self._view = DeviceView.unknown(profile.encoding.velec_ids)
        self._acks = AckLog()
        self._since: dict[int, int] = {}  # pad -> number of the change that last set it
        self._seq_written = 0
        self._changed_at = now  # when the wanted state last changed (tidying waits)
        # Was the last stim off acknowledged with nothing that can stimulate sent since?
        self._off_confirmed = True
        self._warned = False
        self._link_state = "closed"
        self._identity: Identity | None = None
        self._stopped = False
        self._stop_reason: str | None = None
        self._stop_requests = 0  # emergency stops asked for ...
        self._stops_done = 0  # ... and how many of them the last finished stop sequence covered
        self._stops_taken = 0  # ... and how many the writer's last stop sequence took on
        self._latches = 0  # every time stimulation latched off (a stop, a loss), never reset
        # The emergency stop's stim off, sent by the caller (the writer's replies.Pending:
        # the core keeps it for the stop sequence and never looks into it).
        self._stop_off_sent: Any = None
        # A stop for replies out of step, waiting for the quiet time after the last stop.
        self._deferred_stop: str | None = None
        self._quiet_until = -math.inf  # no stop for replies out of step before this
        self._closing = False  # the closing stop is under way: replies after it mislead
        self._last_error: str | None = None
        self._messages: deque[str] = deque(maxlen=50)
        self._watchdog = Watchdog(watchdog_s) if watchdog_s else None
        self._generation = 0  # bumps on every (re)connect and loss; old writers exit
        # Inputs so far, and how many the writer's last next_action saw: one that comes
        # between its "idle" and its wait is not slept through (CoreLock.wait_input).
        self.changes = 0
        self.seen = 0

    # -- reading ---------------------------------------------------------------------
    @property
    def caps(self) -> Caps:
        return self.encoder.caps

    @property
    def generation(self) -> int:
        return self._generation

    @property
    def latches(self) -> int:
        """How many times stimulation has latched off: a rearm unlatches only those it saw."""
        return self._latches

    @property
    def connected(self) -> bool:
        return self._link_state == "connected"

    @property
    def stop_pending(self) -> bool:
        """A stop sequence asked for and not yet done (running, or waiting for its turn)."""
        return self._stop_due() or self._deferred_stop is not None

    def _stop_due(self) -> bool:
        return self._stop_requests != self._stops_done

    def identity(self) -> Identity | None:
        return self._identity if self.connected else None

    def current(self, gen: int) -> bool:
        """Is the connection ``gen`` still the live one?"""
        return gen == self._generation and self.connected

    def snapshot(self, url: str, traffic_error: str | None, sent: tuple[int, int]) -> StimState:
        return StimState(
            link=self._link_state,
            url=url,
            identity=self._identity,
            stopped=self._stopped,
            stop_reason=self._stop_reason,
            desired=dict(self._wanted.pads),
            active=self._view.active(),
            frequency_hz=self._view.frequency_hz,
            last_error=self._last_error,
            traffic_error=traffic_error,
            messages=tuple(self._messages),
            bytes_sent=sent[0],
            commands_sent=sent[1],
            seq=self._wanted.seq,
            seq_written=self._seq_written,
            seq_acknowledged=self._acks.seq,
            acknowledged_known=self._acks.last.known,
            stop_pending=self.stop_pending,
        )

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]:
        return list(self._acks.entries) if since is None else self._acks.since(since)

    def idle(self) -> bool:
        """Everything asked so far sent and acknowledged, nothing pending."""
        w = self._wanted
        return (
            not self.stop_pending
            and self._seq_written >= w.seq
            and w.pulse_seq is None
            and w.off_at is None
            and self._next_step() is None
        )

    def _next_step(self) -> Step | None:
        """The planner's next command. While stopped, none that may start
        stimulation, whatever the planner says: the latch holds against a planner bug."""
        w = self._wanted
        step = self.planner(
            self.encoder, self._view, dict(w.pads), self.anodes, w.frequency_hz, since=self._since
        )
        if step is not None and self._stopped and may_stimulate(step.command.line):
            return None
        return step

    def unseen_input(self) -> bool:
        """An input came that the writer's last :meth:`next_action` did not see."""
        return self.changes != self.seen

    def _notify(self) -> None:
        """Something changed: the lock wakes every waiter, the idle writer too."""
        self.changes += 1

    # -- connection ------------------------------------------------------------------
    def begin_connection(self, now: float) -> int:
        """A new link is up, not yet identified: nothing about the box is known."""
        self._generation += 1
        self._link_state = "connected"
        self._identity = None
        self._closing = False
        self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids), now)
        self._wanted = Wanted(seq=self._wanted.seq, frequency_hz=self.profile.defaults.frequency_hz)
        return self._generation

    def identified(self, identity: Identity, view: DeviceView, now: float) -> None:
        """The handshake's silent state, acknowledged."""
        self._identity = identity
        self._acks.doubt = False  # the handshake's stim off was acknowledged
        self._off_confirmed = True
        self._set_view(view, now)
        self._wanted.frequency_hz = view.frequency_hz
        if self._watchdog:
            self._watchdog.feed(now)

    def view(self) -> DeviceView:
        return self._view

    def end_connection(self, state: str) -> None:
        self._link_state = state
        self._generation += 1
        self._notify()

    def unconfirmed_off(self, where: str) -> str | None:
        """At close: the warning, once, if the last stim off was never acknowledged."""
        if self._off_confirmed or self._warned:
            return None
        self._warned = True
        what = f"stim off was not acknowledged ({where}): {MAY_BE_ON}"
        self._stop_reason, self._last_error, self._stopped = what, what, True
        self._latches += 1
        return what

    def lose(self, why: str, now: float) -> str | None:
        """The link is gone: latch, want nothing, know nothing. The event text, or None
        if it was not connected."""
        if not self.connected:
            return None
        self._link_state = "disconnected"
        self._stopped = True
        self._latches += 1
        may_be_on = "" if self._off_confirmed else f": {MAY_BE_ON}"
        self._stop_reason = f"link lost: {why}{may_be_on}"
        self._want({}, now)
        # What the box does now is unknown: show nothing as acknowledged.
        self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids), now)
        self._generation += 1
        self._notify()
        return f"link lost: {why}{may_be_on}"

    def message(self, text: str, is_reply: bool, now: float) -> str | None:
        """A line from the box nobody asked for. The reason to stop now, if it is a reply
        that answers nothing we asked (then: the emergency stop)."""
        self._messages.append(text)
        # A reply that answers nothing we asked: another program is commanding the
        # box, or replies are out of step. Either way the box may not run what we
        # think: plan from an unknown state (every slot deselected first).
        surprise = is_reply and self._identity is not None and self.connected
        if not surprise or self._closing:
            return None
        was_off = self._off_confirmed  # nothing that can stimulate sent since a stop
        self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids), now)
        self._off_confirmed = False
        reason = (
            f"unexpected reply {text[:40]!r}: another program may be commanding the box,"
            " or its replies are out of step"
        )
        quiet = was_off and now < self._quiet_until
        if self._stop_due() or self._deferred_stop or quiet:
            # One more stop once the one under way (or the quiet time after it) is over;
            # meanwhile ``stim off`` is on its way or confirmed, and nothing else goes.
            if self._deferred_stop is None:
                self._deferred_stop = reason
                self._stop_reason = self._stop_reason if self._stopped else reason
                self._stopped = True
                self._latches += 1
                self._want({}, now)
            return None
        return reason

    def begin_close(self) -> None:
        """The closing stop comes next: a reply nobody asked for after this (a doubled
        one) no longer casts doubt on it, nor stops again."""
        self._closing = True

    def note_error(self, text: str) -> None:
        self._last_error = text

    # -- wanted state ----------------------------------------------------------------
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
        if not self.connected:
            raise NotConnected(f"stimulator not connected ({self._link_state}); reconnect first")
        if self._stopped:
            raise StimulationStopped(f"stimulation stopped ({self._stop_reason}); rearm first")

    def set_active(
        self, pads: Mapping[int, float | PadDrive], width_us: int | None, now: float
    ) -> int:
        drives = {}
        for pad, value in pads.items():
            drive = self._drive(pad, value, width_us)
            if drive is not None:
                drives[pad] = drive
        if drives:
            self._check_can_stimulate()
        return self._want(drives, now)

    def pulse(self, pad: int, amp_ma: float, width_us: int | None, ms: float, now: float) -> int:
        drive = self._drive(pad, amp_ma, width_us)
        self._check_can_stimulate()
        return self._want({pad: drive} if drive else {}, now, pulse_ms=ms)

    def want(self, drives: dict[int, PadDrive], now: float) -> int:
        """Exactly these (already checked) drives; ``{}``: all off."""
        return self._want(drives, now)

    def _want(self, drives: dict[int, PadDrive], now: float, pulse_ms: float | None = None) -> int:
        w = self._wanted
        w.seq += 1
        for pad in set(w.pads) | set(drives):
            if w.pads.get(pad) != drives.get(pad):
                self._since[pad] = w.seq
        w.pads = drives
        self._changed_at = now
        w.pulse_seq, w.off_at = (w.seq, None) if pulse_ms is not None else (None, None)
        w.pulse_ms = pulse_ms or 0.0
        self._notify()
        return w.seq

    def set_frequency(self, hz: int) -> None:
        self._wanted.frequency_hz = hz
        self._notify()

    # -- claims ------------------------------------------------------------------------
    def claim(self, caps: Caps, anodes: tuple[int, ...], now: float) -> tuple[int, frozenset[int]]:
        """A new claim: (its key, the pads the box runs that it forbids). The caller holds
        the channel's write lock, so nothing encoded under the older caps is sent after."""
        for pad in anodes:
            check_pad(pad, self.profile.pad_count)
        key = next(self._claim_keys)
        self._claims[key] = (caps, frozenset(anodes))
        return key, self._claims_changed(now)

    def change_claim(
        self, key: int, caps: Caps | None, anodes: tuple[int, ...] | None, now: float
    ) -> frozenset[int]:
        """New caps or anodes for a live claim (as :meth:`claim`); a dropped one: nothing."""
        for pad in anodes or ():
            check_pad(pad, self.profile.pad_count)
        if key not in self._claims:
            return frozenset()
        old_caps, old_anodes = self._claims[key]
        self._claims[key] = (
            old_caps if caps is None else caps,
            old_anodes if anodes is None else frozenset(anodes),
        )
        return self._claims_changed(now)

    def drop_claim(self, key: int, now: float) -> None:
        """The claim is gone: what it alone forbade may be driven again (as :meth:`claim`)."""
        if self._claims.pop(key, None) is not None:
            self._claims_changed(now)

    def forbidden_running(self) -> frozenset[int]:
        """The pads the box is known to run that the claims forbid (above a cap, an anode)."""
        return self._forbidden(self._view.active())

    def _claims_changed(self, now: float) -> frozenset[int]:
        """The claims in force now: the lowest cap on every pad, every anode.
        Wanted pads they forbid are turned off (never clipped); returns the ones the box
        still runs."""
        claims = list(self._claims.values())
        pads = {p for caps, _ in claims for p in caps.pad_caps_ma}
        self.encoder = Encoder(
            self.profile,
            Caps(
                min(caps.global_cap_ma for caps, _ in claims),
                {p: min(caps.pad_caps_ma.get(p, math.inf) for caps, _ in claims) for p in pads},
            ),
        )
        self.anodes = tuple(sorted(set().union(*(anodes for _, anodes in claims))))
        forbidden = self._forbidden(self._wanted.pads)
        if forbidden:
            keep = {p: d for p, d in self._wanted.pads.items() if p not in forbidden}
            self._last_error = f"turned off: pads {sorted(forbidden)} are above a cap or anodes now"
            self._want(keep, now)
        return self._forbidden(self._view.active())

    def _forbidden(self, pads: Mapping[int, PadDrive]) -> frozenset[int]:
        out = set()
        for pad, d in pads.items():
            if pad in self.anodes:
                out.add(pad)
                continue
            try:
                check_amp(pad, d.amp_ma, self.profile.limits, self.caps)
            except InputError:
                out.add(pad)
        return frozenset(out)

    def feed_watchdog(self, now: float) -> None:
        if self._watchdog:
            self._watchdog.feed(now)

    def rearm(self, latches: int | None, now: float) -> None:
        """Unlatch (the caller waited for any running stop sequence). ``latches``: the
        count when the rearm was asked for; a stop that latched since (a watchdog, a
        refused state, F12 from elsewhere) was not seen by whoever asked, and stands."""
        if latches is not None and self._latches != latches:
            raise StimulationStopped(
                f"stopped again while the rearm waited ({self._stop_reason}); "
                "rearm again to allow stimulation"
            )
        if self.stop_pending and self.connected:
            raise StimulationStopped("the stop sequence is still running")
        if not self.connected:
            raise NotConnected(f"stimulator not connected ({self._link_state}); reconnect first")
        self._stopped, self._stop_reason = False, None
        if self._watchdog:
            self._watchdog.feed(now)

    # -- the acknowledged record -----------------------------------------------------
    def _set_view(self, view: DeviceView, t: float) -> None:
        """The device view changed at clock time ``t`` (an acknowledged command, a stop, a
        loss)."""
        self._view = view
        w = self._wanted
        entry = self._acks.update(view, t, w.pads, self._since, w.seq)
        if entry is not None and self.on_acknowledged is not None:
            try:
                self.on_acknowledged(entry)
            except Exception as e:  # a listener's bug is reported, it stops nothing
                self._last_error = f"acknowledgement listener failed: {e!r}"

    # -- the writer: plan the next action, judge it current, record it -----------------
    def next_action(self, now: float) -> Action:
        """The writer's next action at clock time ``now``: a stop sequence, one command, or
        nothing (idle: nothing is due before :meth:`next_deadline` or a new input).

        Fires due timers first (pulse end, watchdog); a state the encoder refuses
        latches a stop in the same call (no rearm can slip in before it)."""
        action = self._next_action(now)
        self.seen = self.changes
        return action

    def _next_action(self, now: float) -> Action:
        fired = self._timers(now)
        if self._stop_due():
            return Action("stop", fired)
        if self._deferred_stop is not None:
            # Replies out of step, answered by a stop once the quiet time is over: nothing
            # else goes out meanwhile (each command's reply could be out of step again,
            # and every one that was reset the box's state to plan from: a storm).
            return Action("idle", fired)
        w = self._wanted
        try:
            step = self._next_step()
        except InputError as e:  # a value the encoder refuses: never sent, stop
            fired = f"refused to encode: {e}"
            self._request_stop(fired, now)
            self._last_error = f"refused: {e}"
            return Action("stop", fired)
        if step is None:
            self._mark_written(w.seq, now)
            # Nothing to send: the box already runs what is wanted, so the states
            # asked since the last reply (superseded before they went out) are
            # settled; the record says so (else a coalesced state stays "planned").
            self._set_view(self._view, now)
            tidying = self._tidying()
            if tidying is not None and now >= tidying[0]:
                return Action("step", fired, tidying[1], w.seq, self.encoder, self._view)
            return Action("idle", fired)
        return Action("step", fired, step, w.seq, self.encoder, self._view)

    def next_deadline(self) -> float | None:
        """Clock time the next :meth:`next_action` is due with no new input: a pulse's end,
        the watchdog's expiry, the quiet time a stop for replies out of step waits for,
        tidying. None: nothing is due until an input."""
        if self._deferred_stop is not None:
            return self._quiet_until  # nothing else goes out meanwhile (next_action)
        tidying = self._tidying()
        due = [
            t
            for t in (
                self._wanted.off_at,
                self._watchdog_due(),
                None if tidying is None else tidying[0],
            )
            if t is not None
        ]
        return min(due) if due else None

    def _tidying(self) -> tuple[float, Step] | None:
        """When free slots are to be tidied, and how: only once the box runs
        nothing, nothing is wanted or latched, and the wanted state has not changed for
        ``TIDY_AFTER_S``; None: nothing to tidy, or not now."""
        w = self._wanted
        quiet = not w.pads and w.pulse_seq is None and w.off_at is None
        if not quiet or self._stopped or self._view.active():
            return None
        tidy = tidy_step(self.encoder, self._view, self.anodes)
        return None if tidy is None else (self._changed_at + TIDY_AFTER_S, tidy)

    def _timers(self, now: float) -> str | None:
        w = self._wanted
        if w.off_at is not None and now >= w.off_at:
            self._want({}, now)
        deferred = self._deferred_stop
        if deferred is not None and not self._stop_due() and now >= self._quiet_until:
            self._request_stop(deferred, now, latch=False)  # latched when it was asked for
            return deferred
        wd = self._watchdog
        if wd and wd.expired(now) and (w.pads or self._view.active()) and not self._stop_due():
            reason = f"watchdog: no UI heartbeat for {wd.timeout_s:g} s"
            self._request_stop(
                reason, now
            )  # the writer runs the stop sequence next, stim off first
            return reason
        return None

    def _watchdog_due(self) -> float | None:
        wd = self._watchdog
        if wd is None or not (self._wanted.pads or self._view.active()):
            return None
        return wd.last_feed + wd.timeout_s + 1e-6  # expired() is strict

    def about_to_send(self, action: Action, gen: int) -> int | None:
        """After pacing: the seq this step's last byte completes, or None if the action is
        stale (a newer state, a stop, another connection: plan again, send nothing)."""
        assert action.step is not None
        if gen != self._generation or self._stop_due() or self._wanted.seq != action.seq:
            return None
        w = self._wanted
        done = settled_upto(action.step.after, w.pads, self._since, w.seq)
        if may_stimulate(action.step.command.line):
            self._off_confirmed = False  # from its first byte on, the box may be on
        return done

    def encoder_is(self, encoder: Encoder | None) -> bool:
        return self.encoder is encoder

    def mark_written(self, seq: int, t: float) -> None:
        self._mark_written(seq, t)

    def _mark_written(self, seq: int, t: float) -> None:
        """Every state up to ``seq`` is on the wire."""
        w = self._wanted
        if seq > self._seq_written:
            self._seq_written = seq
            if w.pulse_seq is not None and seq >= w.pulse_seq and w.off_at is None:
                w.off_at = t + w.pulse_ms / 1000.0
                w.pulse_seq = None
            self._notify()
            if self.on_state_written:
                self.on_state_written(seq, t)

    def commit(self, action: Action, t: float) -> None:
        """The box acknowledged the step: it runs ``step.after`` from ``t`` on. Unless the
        view was reset meanwhile (a loss, a surprise reply): then planning starts again
        from "unknown", which is always safe."""
        assert action.step is not None
        if self._view is action.planned_from:
            self._set_view(action.step.after, t)
        self._notify()

    def failed(self, line: str, now: float) -> None:
        """A command failed: its effect is unknown until a stim off is acknowledged."""
        self._acks.doubt = True
        self._set_view(marked_unknown(self._view, line), now)

    # -- the stop sequence: latch, stim off, deselects, their bookkeeping -------------
    def begin_stop(self, reason: str, now: float) -> bool:
        """Latch stopped, want nothing, and have the writer run a stop sequence. True if
        connected (then ``stim off`` goes out now, ahead of anything planned)."""
        self._request_stop(reason, now)
        return self.connected

    def _request_stop(self, reason: str, now: float, latch: bool = True) -> None:
        """``latch=False``: the latch was counted already (a stop that waited its turn)."""
        self._stop_reason = self._stop_reason if self.stop_pending else reason
        self._stopped = True
        self._latches += latch
        self._stop_requests += 1
        self._deferred_stop = None  # this stop answers it too
        self._want({}, now)

    def stopped_elsewhere(
        self, reason: str, off_at: float | None, deselected: tuple[int, ...], now: float
    ) -> None:
        """The guardian stopped the box: latched as by :meth:`begin_stop` (this driver's own
        stop sequence follows), and what the box acknowledged of the guardian's stop is what
        it runs from ``off_at`` (clock time) on: nothing, those velecs deselected. ``off_at``
        None: the box never acknowledged that stim off, so it may run anything."""
        self._request_stop(reason, now)
        if off_at is None:
            self._off_confirmed = False
            self._set_view(DeviceView.unknown(self.profile.encoding.velec_ids), now)
            return
        # Every line the guardian sent before its stim off was answered before it said
        # so; every line after, it dropped: the box is off, whatever was wanted since.
        self._acks.doubt = False
        self._off_confirmed = True
        view = replace(self._view, stim_on=False)
        for vid in deselected:
            if vid in view.slots:
                view = view.with_slot(vid, replace(view.slots[vid], selected=False))
        self._set_view(view, max(off_at, self._acks.last.t))

    def stop_off_sent(self, pending: Any) -> None:
        """The caller's ``stim off`` for the stop asked last, for the writer to confirm;
        dropped if the writer took that stop first (it sent a stim off of its own): a stim
        off handed over late never stands for a later stop."""
        if self._stops_taken < self._stop_requests:
            self._stop_off_sent = pending
            self._notify()

    def take_stop(self) -> StopJob[Any]:
        pending, self._stop_off_sent = self._stop_off_sent, None
        self._stops_taken = self._stop_requests
        return StopJob(pending, self._stop_requests)

    def off_acknowledged(self, t: float) -> None:
        self._acks.doubt = False  # nothing runs now, whatever was in doubt
        self._off_confirmed = True
        self._set_view(replace(self._view, stim_on=False), t)

    def slot_now(self, vid: int, slot: Slot, now: float) -> None:
        """A stop's deselect (or a 0 mA overwrite) of velec ``vid`` was acknowledged."""
        self._set_view(self._view.with_slot(vid, slot), now)

    def deselected(self, vid: int, now: float) -> None:
        slot = replace(self._view.slots[vid], selected=False)
        self._set_view(self._view.with_slot(vid, slot), now)

    def finish_stop(self, job: StopJob, now: float) -> None:
        self._stops_done = job.covers
        self._quiet_until = now + OUT_OF_STEP_QUIET_S
        self._notify()

    def retry_stop(self) -> None:
        """A stop that did not reach the device is not a stop: run another."""
        self._stop_requests += 1
        self._notify()
