"""The driver's writer thread: plan one command, send it, check its reply, repeat.

Kept apart from :mod:`psychotact.stim.driver` so the loop reads top to bottom.
Errors never vanish: an error reply or a reply timeout during stimulation stops
stimulation (latched) and is kept as the state's ``last_error``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from psychotact.errors import DeviceError, InputError
from psychotact.stim.commands import Expect, ReplyKind
from psychotact.stim.planner import DeviceView, Slot, Step, clear_slot, settled_upto

if TYPE_CHECKING:
    from psychotact.stim.driver import Stimulator

IDLE_WAKE_S = 0.05
STOP_ATTEMPTS = 3  # a device that does not acknowledge stim off this often counts as lost


def _timers(stim: Stimulator) -> str | None:
    """Pulse end and watchdog (condition held); a stop reason if the watchdog fired."""
    now = stim.clock.now()
    w = stim._wanted
    if w.off_at is not None and now >= w.off_at:
        stim._want({})
    wd = stim._watchdog
    if wd and wd.expired(now) and (w.pads or stim._view.active()) and not stim._stop_pending:
        reason = f"watchdog: no UI heartbeat for {wd.timeout_s:g} s"
        stim._request_stop(reason)  # the loop runs the stop sequence next, stim off first
        return reason
    return None


def run_writer(stim: Stimulator, gen: int) -> None:
    """The writer thread. Whatever goes wrong in it stops stimulation, latched, reported:
    an exception restarts the loop after a stop (the loop then runs the stop sequence);
    after ``STOP_ATTEMPTS`` of them the link counts as lost (``stim off`` written raw)."""
    crashes = 0
    while gen == stim._generation:
        try:
            _write_loop(stim, gen)
            return
        except Exception as e:
            crashes += 1
            if gen != stim._generation:
                return
            stim._writer_failed(e, give_up=crashes >= STOP_ATTEMPTS)


def _write_loop(stim: Stimulator, gen: int) -> None:
    failed_stops = 0
    last_was_definition = False
    last_reply_at = stim.clock.now()
    while True:
        with stim._cond:
            if gen != stim._generation:
                return
            fired = _timers(stim)
            if stim._stop_requests != stim._stops_done:
                step = None
                stop = True
            else:
                stop = False
                w = stim._wanted
                seq, wanted, freq = w.seq, dict(w.pads), w.frequency_hz
                encoder = stim.encoder
                planned_from = stim._view
                try:
                    step = stim.planner(
                        encoder, stim._view, wanted, stim.anodes, freq, since=stim._since
                    )
                except InputError as e:  # a value the encoder refuses: never sent, stop
                    # Latched under the same lock: no rearm can slip in before the stop.
                    fired = f"refused to encode: {e}"
                    stim._request_stop(fired)
                    stim._last_error = f"refused: {e}"
                    step, stop = None, True
                if not stop and step is None:
                    _state_written(stim, seq, stim.clock.now())
                    real_wait = IDLE_WAKE_S
                    if w.off_at is not None:
                        real_wait = min(real_wait, stim.clock.real(w.off_at - stim.clock.now()))
                    stim._cond.wait(real_wait)
                    continue
        if fired:
            stim._event(f"STOP: {fired}")
        if stop:
            try:
                stop_sequence(stim)
                failed_stops = 0
            except DeviceError as e:
                stim._note_error(f"stop sequence: {e}")
                failed_stops += 1
                if gen == stim._generation and stim._link_state == "connected":
                    if failed_stops >= STOP_ATTEMPTS:
                        stim._lost(f"stim off not acknowledged {failed_stops} times")
                        return
                    # Try again: a stop that did not reach the device is not a stop.
                    with stim._cond:
                        stim._stop_requests += 1
                        stim._cond.notify_all()
            last_was_definition = False
            continue
        assert step is not None
        _pace(stim, step, last_was_definition, last_reply_at)
        with stim._cond:
            if gen != stim._generation or stim._stop_pending:
                continue
            if stim._wanted.seq != seq:  # changed while pacing: plan again, send nothing stale
                continue
            # Which changes this command's last byte completes (under the newest wanted).
            done = settled_upto(step.after, stim._wanted.pads, stim._since, stim._wanted.seq)
            if may_stimulate(step.command.line):
                stim._off_confirmed = False  # from its first byte on, the box may be on
        try:
            pending = stim._send_planned(step.command, encoder)
            if pending is None:  # new caps since planning: plan again under them
                continue
            sent_at = stim.clock.now()
            with stim._cond:
                _state_written(stim, done, sent_at)
            stim._expect(pending, Expect.OK)
            last_reply_at = stim.clock.now()
        except InputError as e:  # the gate refused the line: nothing of it was sent
            stim.emergency_stop(f"refused to send: {e}")
            stim._note_error(f"refused: {e}")
            continue
        except DeviceError as e:
            if gen != stim._generation or stim._link_state != "connected":
                return
            with stim._cond:
                # The command may or may not have taken effect: nothing is known until
                # stim off is acknowledged.
                stim._acks.doubt = True
                stim._set_view(_marked_unknown(stim._view, step.command.line))
            stim.emergency_stop(f"device problem: {e}")
            stim._note_error(str(e))
            continue
        with stim._cond:
            # Unless the view was reset meanwhile (a loss, a surprise reply): then the
            # planner starts again from "unknown", which is always safe.
            if stim._view is planned_from:
                stim._set_view(step.after, pending.replied_at)
            stim._cond.notify_all()
        last_was_definition = step.is_definition


def _pace(stim: Stimulator, step: Step, last_was_definition: bool, last_reply_at: float) -> None:
    link = stim.profile.link
    gap = link.command_gap_ms / 1000.0
    if step.command.line == "stim on" and last_was_definition:
        gap = max(gap, link.definition_to_stim_on_ms / 1000.0)
    wait = last_reply_at + gap - stim.clock.now()
    if wait > 0:
        stim.clock.sleep(wait)


def _state_written(stim: Stimulator, seq: int, t: float) -> None:
    """Every state up to ``seq`` is on the wire (called with the condition held)."""
    w = stim._wanted
    if seq > stim._seq_written:
        stim._seq_written = seq
        if w.pulse_seq is not None and seq >= w.pulse_seq and w.off_at is None:
            w.off_at = t + w.pulse_ms / 1000.0
            w.pulse_seq = None
        stim._cond.notify_all()
        if stim.on_state_written:
            stim.on_state_written(seq, t)


def may_stimulate(line: str) -> bool:
    """Can this command start or change stimulation (so the box may be on after it)?"""
    if line.startswith("stim "):
        return line != "stim off"
    return line.startswith("velec ") and "*selected 1" in line


def _marked_unknown(view: DeviceView, line: str) -> DeviceView:
    """After a failed velec command its slot may hold anything: deselect it before reuse."""
    parts = line.split()
    if len(parts) > 1 and parts[0] == "velec" and parts[1].isdigit():
        vid = int(parts[1])
        if vid in view.slots:
            return view.with_slot(vid, Slot(selected=True, unknown=True))
    return view


def stop_sequence(stim: Stimulator) -> None:
    """Run by the writer: confirm stim off, then deselect all our velecs.

    ``stim off`` must be acknowledged (else this raises and the writer tries again). A
    deselect the box refuses with an error (a strict box, for a slot it never had) is not
    fatal: that slot is overwritten at 0 mA, unselected, instead, and a warning shown.
    """
    with stim._cond:
        pending, stim._stop_off_sent = stim._stop_off_sent, None
        covers = stim._stop_requests
    try:
        if pending is None:
            pending = stim._send(stim.encoder.stim_off())
        stim._expect(pending, Expect.OK)
        with stim._cond:
            stim._acks.doubt = False  # nothing runs now, whatever was in doubt
            stim._off_confirmed = True
            stim._set_view(replace(stim._view, stim_on=False), pending.replied_at)
        for vid in stim.profile.encoding.velec_ids:
            reply = stim.request(stim.encoder.deselect(vid))
            if reply.kind == ReplyKind.ERROR:
                _clear_refused_slot(stim, vid, reply.text)
                continue
            if not reply.answers(Expect.OK):
                raise DeviceError(f"stimulator answered the stop's deselect with {reply.text!r}")
            with stim._cond:
                slot = stim._view.slots[vid]
                stim._set_view(stim._view.with_slot(vid, replace(slot, selected=False)))
    finally:
        with stim._cond:
            stim._stops_done = covers
            stim._cond.notify_all()


def _clear_refused_slot(stim: Stimulator, vid: int, answer: str) -> None:
    with stim._cond:
        step = clear_slot(stim.encoder, stim._view, vid, stim.anodes)
    stim._expect(stim._send(step.command), Expect.OK)
    with stim._cond:
        stim._set_view(stim._view.with_slot(vid, step.after.slots[vid]))
    stim._device_warning(
        f"the box refused to deselect velec {vid} ({answer!r}); it was overwritten at 0 mA"
    )
