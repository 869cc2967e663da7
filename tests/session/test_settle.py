"""A presentation's delivery is built from the driver's acknowledgement log, and only from it."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import pytest

from psychotact.cli import main
from psychotact.files.protocols import protocol_for
from psychotact.model.default_mapping import default_mapping
from psychotact.session import stimulus
from psychotact.session.log import read_rows
from psychotact.session.observer import SimulatedObserver, skin_for
from psychotact.session.plan import ON_TIME_TOLERANCE_S, PadChange, StimulusPlan
from psychotact.session.settle import Asked, Played, acknowledged, delivery_fault
from psychotact.session.stimulus import Deliverer
from psychotact.stim.acks import Acknowledged
from psychotact.stim.clock import VirtualClock
from psychotact.stim.commands import PadDrive
from psychotact.stim.events import read_stim_events
from psychotact.stim.state import StimState

FD = protocol_for("FD")
MAPPING = default_mapping()


class ScriptedBox:
    """A driver whose box acknowledges each state after the latency its script says (the
    next state's reply may overtake: a slow definition, then a quick deselect)."""

    def __init__(self, latencies: list[float]) -> None:
        self.clock = VirtualClock()
        self.latencies = list(latencies)
        self.log: list[Acknowledged] = [Acknowledged(0.0, {}, 0)]
        self.seq = 0

    def set_active(self, pads: Mapping[int, float | PadDrive], width_us: int | None = None) -> int:
        self.seq += 1
        drives = {
            p: d if isinstance(d, PadDrive) else PadDrive(float(d), width_us or 100)
            for p, d in pads.items()
        }
        at = self.clock.now() + self.latencies.pop(0)
        self.log.append(Acknowledged(at, drives, self.seq))
        self.log.sort(key=lambda e: e.t)
        return self.seq

    def all_off(self) -> int:
        return self.set_active({})

    def _due(self) -> list[Acknowledged]:
        return [e for e in self.log if e.t <= self.clock.now()]

    @property
    def state(self) -> StimState:
        return StimState(
            link="connected",
            url="script://",
            identity=None,
            stopped=False,
            stop_reason=None,
            desired={},
            active=dict(self._due()[-1].pads),  # what a poll of the driver sees now
            frequency_hz=None,
            last_error=None,
            seq=self.seq,
            seq_written=self.seq,
        )

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        self.clock.sleep(max(0.0, max(e.t for e in self.log) - self.clock.now()))
        return True

    acknowledged_within_s = 10.0  # its script's replies all come (wait_idle waits for the last)

    def acknowledged(self, since: float | None = None) -> list[Acknowledged]:
        due = self._due()
        if since is None:
            return due
        older = [e for e in due if e.t <= since]
        return [*older[-1:], *(e for e in due if e.t > since)]


def test_a_state_shorter_than_a_poll_is_delivered_as_the_box_acknowledged_it() -> None:
    """#29 item 3: the deliverer polled the driver every 4 ms and rebuilt the timeline from
    what it saw; a state the box confirmed for 1 ms between two polls was in the
    acknowledgement log (so in events.tsv) but not in what the simulated subject felt."""
    box = ScriptedBox([0.0205, 0.0006, 0.001])  # {1} confirmed at 20.5 ms, {1,2} at 20.6
    plan = StimulusPlan(
        "index",
        (
            PadChange(0.0, frozenset({1})),
            PadChange(0.02, frozenset({1, 2})),
            PadChange(0.5, frozenset()),
        ),
    )
    deliverer = Deliverer(box, {1: 2.0, 2: 2.5}, box.clock)
    d = deliverer.deliver(plan, frozenset({1, 2}))
    log = [e for e in box.acknowledged(0.0) if e.t > 0]
    assert [c.pads for c in d.changes] == [frozenset(e.pads) for e in log]
    assert d.changes[0] == PadChange(0.0, frozenset({1}), ((1, 2.0, 100),))
    assert d.changes[1].t == pytest.approx(0.0001)  # shorter than any poll
    assert d.onset == pytest.approx(0.0205) and d.offset == pytest.approx(0.501)
    assert d.on_s == pytest.approx(0.4805) and delivery_fault(d) is None
    # what the simulated subject is given to feel is that timeline, state for state
    felt: list[tuple[PadChange, ...]] = []
    observer = SimulatedObserver(FD, MAPPING, 1, skin=skin_for(FD, {1: 2.0, 2: 2.5}, {}))
    original = observer.perceive
    observer.perceive = lambda changes, rng: felt.append(tuple(changes)) or original(changes, rng)  # type: ignore[method-assign]
    observer.answer(d.changes)
    assert felt == [d.changes]


def _played(**kw: object) -> Played:
    base: dict[str, object] = dict(
        start=10.0, end=12.0, expected=frozenset({1}), planned=frozenset({1}), planned_on_s=1.0
    )
    return Played(**{**base, **kw})  # type: ignore[arg-type]


def _on(t: float, *pads: int) -> Acknowledged:
    return Acknowledged(t, {p: PadDrive(2.0, 100) for p in pads}, 0)


def test_the_delivery_is_the_window_of_the_log() -> None:
    entries = [_on(9.0), _on(10.1, 1), _on(10.1, 1), _on(11.1), _on(12.5, 1)]
    d = acknowledged(_played(), entries)
    assert (d.onset, d.offset, d.on_s) == (10.1, 11.1, pytest.approx(1.0))
    assert [c.pads for c in d.changes] == [frozenset({1}), frozenset()]  # repeats merged
    assert d.ended and d.sent and delivery_fault(d) is None  # 12.5 is after the window
    # the box already running at the window's start: from the start
    d = acknowledged(_played(), [_on(9.0, 1), _on(11.0)])
    assert d.onset == 10.0 and d.on_s == 1.0
    # never acknowledged off: on until the window's end, and said so
    d = acknowledged(_played(), [_on(9.0), _on(10.1, 1)])
    assert not d.ended and d.offset == 12.0 and d.on_s == pytest.approx(1.9)
    assert "did not acknowledge the end" in str(delivery_fault(d))
    # nothing acknowledged: the window
    d = acknowledged(_played(sent=True), [_on(9.0)])
    assert (d.onset, d.offset, d.pads, d.sent) == (10.0, 12.0, frozenset(), True)


def test_a_suspend_in_the_window_is_counted_on_a_clock_that_counts_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """#24 item 9: the monotonic clock skips suspended time; the window measures it."""
    from psychotact.session.clock import SessionClock

    now = [1000.0]
    monkeypatch.setattr(stimulus, "suspend_time", lambda: now[0])
    box = ScriptedBox([0.001])
    clock = SessionClock()
    window = stimulus.Window(box, clock, frozenset({1}))  # type: ignore[arg-type]
    now[0] += 30.0  # asleep 30 s while the session's clock hardly moved
    played = window.played(frozenset({1}), 1.0)
    assert played.suspended_s == pytest.approx(30.0, abs=0.5)
    played = replace(played, end=played.start + 2.0)  # as if the plan had played out
    d = acknowledged(played, [_on(played.start, 1), _on(played.start + 1.0)])
    assert "suspended for 30" in str(delivery_fault(d))


def test_a_state_shorter_than_a_poll_is_in_the_row_and_in_the_events_file(data_dir: Path) -> None:
    """#29 item 3, through a whole session (simulated time: the same every run): each row
    and the events file are one timeline, the box's acknowledgements. The FD plan spreads
    its pads' onsets, so states of 3.3 ms (less than a 4-5 ms poll) come and go; every one
    is in the events file, and each row's pads, onset and offset are those of the events
    in its window."""
    assert main(["subject", "new", "ST1"]) == 0
    args = ["session", "--subject", "ST1", "--task", "FD", "--source", "pads"]
    args += ["--stimulator", "sim://", "--observer", "sim:1", "--amplitude", "2"]
    args += ["--phases", "val", "--repetitions", "1", "--seed", "3", "--speed", "max"]
    assert main(args) == 0
    beh = data_dir / "sub-ST1" / "ses-01" / "beh"
    rows, _ = read_rows(next(beh.glob("*_beh.tsv")))
    events = read_stim_events(next(beh.glob("*_events.tsv")))
    assert rows and all(r.valid for r in rows)
    short = [e for e in events if e.duration < 0.004]
    assert short, "no state shorter than a poll: the test proves nothing"
    rounding = 1e-4  # the trial log's times are written to 0.1 ms
    for row in rows:
        assert row.onset is not None and row.offset is not None
        mine = [e for e in events if row.onset - rounding <= e.onset < row.offset]
        assert mine, row
        assert {p for e in mine for p in e.pads} == set(map(int, row.pads_delivered.split(",")))
        assert mine[0].onset == pytest.approx(row.onset, abs=rounding)
        assert mine[-1].onset + mine[-1].duration == pytest.approx(row.offset, abs=rounding)
        # every state of the window is in the file, back to back, the short ones too
        for a, b in itertools.pairwise(mine):
            assert a.onset + a.duration == pytest.approx(b.onset, abs=2e-6)  # 1 us digits
    assert all(any(e is s for e in events) for s in short)


def _asked(*states: tuple[int, float, frozenset[int]]) -> tuple[Asked, ...]:
    return tuple(Asked(*s) for s in states)


def test_a_state_the_driver_superseded_before_it_went_out_was_not_planned() -> None:
    """#26: on the live path a whole-hand grasp under ``event``/``sequential`` asks states
    faster than the link carries them; the driver sends only the newest (coalesced), and
    the judge called about 1 in 4 such trials "pads not acknowledged" for a pad of a state
    that never went out. What the box was asked is what the log says it settled."""
    one, three = frozenset({1}), frozenset({1, 2, 3})
    # state 1 ({1,2,3}) superseded by 2 ({1}) before it went out: the log settles 2 at once
    entries = [Acknowledged(9.0, {}, 0), _on(10.2, 1), _on(10.9)]
    entries[1] = replace(entries[1], seq=2)
    entries[2] = replace(entries[2], seq=3)
    played = _played(
        planned=three,
        planned_on_s=0.8,
        asked=_asked((1, 10.1, three), (2, 10.15, one), (3, 10.85, frozenset())),
    )
    d = acknowledged(played, entries)
    assert d.planned == one and d.pads == one and delivery_fault(d) is None
    assert d.missing == frozenset()  # the class's pads ({1}) all ran
    # state 1 sent and confirmed (an entry of its own), then 2: both were the box's to run
    ran = [Acknowledged(9.0, {}, 0), replace(_on(10.1, 1, 2, 3), seq=1)]
    ran += [replace(_on(10.2, 1), seq=2), replace(_on(10.9), seq=3)]
    d = acknowledged(played, ran)
    assert d.planned == three and d.pads == three and delivery_fault(d) is None
    # state 2 sent, never confirmed (nothing settled past 1): its pads stay planned
    lost = [Acknowledged(9.0, {}, 0), replace(_on(10.1, 1, 2, 3), seq=1)]
    d = acknowledged(
        _played(asked=_asked((1, 10.05, three), (2, 10.5, frozenset({1, 4})))), lost[:2]
    )
    assert d.planned == frozenset({1, 2, 3, 4})
    assert "pads 4 not acknowledged" in str(delivery_fault(d))


def test_the_live_windows_plan_is_what_the_real_driver_did_not_coalesce() -> None:
    """The real driver on simulated time: {1,2,3} asked, then {1} before the writer ran
    (coalesced: never sent), then all off. Judged "pads 2-3 not acknowledged" before."""
    from psychotact.stim.driver import open_stimulator

    clock = VirtualClock()
    with open_stimulator("sim://", clock=clock) as stim:
        window = stimulus.Window(stim, clock, frozenset({1}))
        window.set_active({1: 2.0, 2: 2.0, 3: 2.0})
        window.set_active({1: 2.0})  # nothing went out between the two
        clock.sleep(0.3)
        window.all_off()
        assert stim.wait_idle()
        d = window.delivery()  # planned None: what was asked through it, the live loop's
        assert stim.simulator is not None
        ran = {p for e in stim.simulator.timeline for p in e.pads}
    assert ran == {1}  # the box never ran 2 or 3
    assert d.pads == frozenset({1}) == d.planned and d.ended
    assert delivery_fault(d) is None


def test_a_state_superseded_by_what_the_box_already_ran_was_not_planned() -> None:
    """#26 item 4: the live loop asked pad 62 (an event's burst, a scan's step) and, before
    the writer ran, the trial's end asked all off: the box already ran nothing, so nothing
    went out and the log settled neither state. Judged "pads 62 not acknowledged" before
    (event and sequential sessions stopped, exit 3): the driver now records them settled."""
    from psychotact.stim.driver import open_stimulator

    clock = VirtualClock()
    with open_stimulator("sim://", clock=clock) as stim:
        window = stimulus.Window(stim, clock, frozenset({1}))
        window.set_active({1: 2.0})
        clock.sleep(0.3)
        window.set_active({})
        assert stim.wait_idle()  # off, acknowledged
        window.set_active({62: 2.0})
        off = window.all_off()  # nothing went out between the two: the box already ran this
        assert stim.wait_idle()
        d = window.delivery()  # planned None: what was asked through it, the live loop's
        assert stim.simulator is not None
        ran = {p for e in stim.simulator.timeline for p in e.pads}
        last = stim.acknowledged()[-1]
    assert ran == {1}  # the box never ran 62
    assert last.seq == off  # every state asked is settled
    assert d.pads == frozenset({1}) == d.planned and d.ended
    assert delivery_fault(d) is None


def test_a_trailing_state_that_never_went_out_does_not_stretch_the_planned_on_time() -> None:
    """#26: the live window's planned on-time was every asked state's span, also of states
    that never went out. Pad 62 asked 0.7 s after the stimulus ended, then all off before
    the writer ran (nothing sent: the box already ran that): the plan stretched to 1 s and
    the trial was judged "the box stimulated 0.30 s, planned 1.0 s" (held up)."""
    from psychotact.stim.driver import open_stimulator

    clock = VirtualClock()
    with open_stimulator("sim://", clock=clock) as stim:
        window = stimulus.Window(stim, clock, frozenset({1}))
        window.set_active({1: 2.0})
        clock.sleep(0.3)
        window.all_off()
        assert stim.wait_idle()  # off, acknowledged
        clock.sleep(0.7)
        window.set_active({62: 2.0})
        window.all_off()  # nothing went out between the two: the box already ran this
        assert stim.wait_idle()
        d = window.delivery()  # planned None: what was asked through it, the live loop's
    assert d.pads == frozenset({1}) == d.planned and d.ended
    assert d.planned_on_s == pytest.approx(0.3, abs=1e-6)
    assert d.on_s == pytest.approx(0.3, abs=0.05)
    assert delivery_fault(d) is None


def test_a_slow_box_s_reply_after_a_cancel_is_waited_for(monkeypatch: pytest.MonkeyPatch) -> None:
    """Deliverer.deliver waited at most 2 s of real time for the replies after a cancel:
    a box slower than that (its replies within the profile's 10 s reply timeout) left a
    row whose all-off was never acknowledged (ended False, the offset a guess). It now
    waits for the box's own acknowledgement, bounded by the link's
    (``acknowledged_within_s``)."""
    from psychotact.stim.clock import MonotonicClock
    from psychotact.stim.driver import open_stimulator
    from psychotact.stim.profile_files import load_profile
    from psychotact.stim.simlink import SimLink

    shipped = load_profile("tactility64")
    link = shipped.link.model_copy(update={"reply_timeout_ms": 10_000})
    profile = shipped.model_copy(update={"link": link})
    late = {"s": 0.0}
    send_back = SimLink._send_back
    monkeypatch.setattr(
        SimLink, "_send_back", lambda self, line, ready: send_back(self, line, ready + late["s"])
    )
    clock = MonotonicClock()
    plan = StimulusPlan("index", (PadChange(0.0, frozenset({1})), PadChange(60.0, frozenset())))
    with open_stimulator("sim://", profile, clock=clock) as stim:
        deliverer = Deliverer(stim, {1: 2.0}, clock)

        def cancelled() -> bool:  # once the box runs pad 1, its replies come 3 s late
            if 1 in stim.state.active:
                late["s"] = 3.0
            return late["s"] > 0

        d = deliverer.deliver(plan, frozenset({1}), cancelled)
        assert stim.acknowledged_within_s >= 10.0  # the link's bound: at least a reply timeout
    assert d.stopped == "cancelled" and d.pads == frozenset({1})
    assert d.ended  # before: the all-off's reply came after the 2 s wait
    assert d.offset - d.onset >= 3.0  # the box ran pad 1 until its late all-off


def test_the_windows_own_settlement_mapped_just_past_its_end_is_the_windows() -> None:
    """#26 item 4, the live sequential session failing under load ('pads 41 not
    acknowledged' for a pad the box was never sent): the trial's end asked all off while a
    scan step (pad 41) waited for the link; the box already ran nothing, so the driver
    settled both as the writer ran, and the window ended right after (the wait for the
    box's replies returns then: 0.1 ms between the two in a run at load 8). The entry's
    time is the driver's clock mapped to the session's with an offset measured once, to
    within a descheduling: mapped past the end, it was cut off, nothing settled the scan
    step, and its pad was planned. An entry of the window's own states (its ``seq`` at most
    the last asked) is the window's, at its end; a later state's entry is not."""
    one = frozenset({1})
    asked = _asked((1, 10.1, one), (2, 11.0, frozenset({1, 41})), (3, 11.05, frozenset()))
    played = _played(end=11.06, planned=frozenset({1, 41}), planned_on_s=None, asked=asked)
    entries = [Acknowledged(9.0, {}, 0), replace(_on(10.2, 1), seq=1)]
    entries += [replace(_on(10.95), seq=1), replace(_on(11.0601), seq=3)]  # 0.1 ms late
    d = acknowledged(played, entries)
    assert d.planned == one and d.pads == one and d.ended
    assert delivery_fault(d) is None
    # a state asked after the window (the next trial's) is not the window's
    later = [*entries[:3], replace(_on(11.5, 7), seq=4)]
    d = acknowledged(played, later)
    assert d.pads == one and "pads 41 not acknowledged" in str(delivery_fault(d))


def test_a_live_trial_read_late_is_held_up_before_any_other_reason() -> None:
    """A live trial whose e-skin reader ran behind the hand past the on-time tolerance (a
    starved reader: the pads followed the touch late) is not valid, and says why; within
    tolerance it is judged on the log as any other."""
    d = acknowledged(_played(), [_on(10.1, 1), _on(11.1)])
    assert delivery_fault(d) is None
    assert delivery_fault(replace(d, lag_s=ON_TIME_TOLERANCE_S)) is None
    late = delivery_fault(replace(d, lag_s=1.7))
    assert late is not None and late.link
    assert late.reason.startswith("the e-skin was read 1.70 s behind the hand")
    assert late.reason.endswith("the session was held up")
    # its lateness explains the rest (a pad the late loop never drove): said first
    missing = acknowledged(_played(planned=frozenset({1, 2})), [_on(10.1, 1), _on(11.1)])
    assert "held up" in str(delivery_fault(replace(missing, lag_s=0.5)))
