"""The stimulator lease: borrows or opens, applies the subject's caps and anodes, and gives
back exactly what it found, with stimulation off, whatever happened while it was held."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psychotact.config import load_settings
from psychotact.errors import DeviceError, InputError
from psychotact.stim.clock import ScaledClock
from psychotact.stim.driver import Stimulator
from psychotact.stim.lease import (
    StimulatorLease,
    applied_caps,
    borrow,
    lease_stimulator,
    restored_caps,
)
from psychotact.stim.safety import EPS_MA, Caps
from psychotact.stim.shared import SharedStimulator
from tests.stim.leasing import (
    FOUND,
    FOUND_ANODES,
    PROFILE,
    SUBJECT,
    SUBJECT_ANODES,
    URL,
    Lender,
)
from tests.stim.leasing import open_found as _open
from tests.stim.leasing import subject_lease as _lease
from tests.stim.operations import carry_out


@pytest.fixture
def shared() -> Iterator[Stimulator]:
    stim = _open()
    yield stim
    stim.close()


def test_a_borrowed_driver_has_the_subjects_caps_and_anodes_then_gets_back_what_it_had(
    shared: Stimulator,
) -> None:
    with _lease(shared) as lease:
        assert lease.stim is shared and not lease.owned
        assert shared.caps == Caps(5.0, {1: 2.0, 2: 3.0})  # never a global above the found
        assert shared.anodes == SUBJECT_ANODES
    assert shared.caps == FOUND
    assert shared.anodes == FOUND_ANODES
    assert shared.state.link == "connected"  # borrowed: not closed


def test_a_lease_closes_only_what_it_opened(shared: Stimulator) -> None:
    with _lease(shared):
        pass
    assert shared.state.link == "connected"
    with _lease(None) as own:
        assert own.owned and own.stim is not shared
        assert own.stim.caps == SUBJECT and own.stim.anodes == SUBJECT_ANODES
        assert own.stim.state.link == "connected"
    assert own.stim.state.link == "closed"
    assert shared.state.link == "connected"


@pytest.mark.parametrize("borrowed", [True, False])
def test_stimulation_ends_off_when_the_body_raises(shared: Stimulator, borrowed: bool) -> None:
    lease = _lease(shared if borrowed else None)
    box = lease.stim.simulator
    assert box is not None
    with pytest.raises(RuntimeError, match="crashed"), lease:
        lease.stim.set_active({1: 1.0, 2: 2.0})
        lease.stim.wait_idle(10)
        assert box.stimulating() == {1: 1.0, 2: 2.0}
        raise RuntimeError("the body crashed")
    assert box.stimulating() == {}
    assert box.violations == []
    if borrowed:
        assert shared.caps == FOUND and shared.anodes == FOUND_ANODES


@pytest.mark.parametrize("how", ["emergency stop", "lost link"])
def test_stimulation_ends_off_after_a_stop_or_a_lost_link(shared: Stimulator, how: str) -> None:
    box = shared.simulator
    assert box is not None
    with _lease(shared) as lease:
        lease.stim.set_active({1: 1.5})
        lease.stim.wait_idle(10)
        if how == "emergency stop":
            lease.stim.emergency_stop("F12", wait=True)
        else:
            assert shared._channel is not None
            shared._channel.link.drop()
            lease.stim.wait_idle(1)
    assert box.stimulating() == {}
    assert shared.caps == FOUND and shared.anodes == FOUND_ANODES


def test_release_is_once_only_and_a_second_call_changes_nothing(shared: Stimulator) -> None:
    lease = _lease(shared)
    lease.release()
    shared.set_caps(Caps(4.0))  # the next holder's
    lease.release()
    assert shared.caps == Caps(4.0)


def test_lowering_a_pads_cap_during_the_lease_is_kept_to_the_found_global(
    shared: Stimulator,
) -> None:
    with _lease(shared) as lease:
        lease.set_caps(Caps(9.0, {1: 0.5}))  # a discomfort on pad 1
        assert shared.caps == Caps(5.0, {1: 0.5})
        with pytest.raises(InputError):
            shared.set_active({1: 1.0})
    assert shared.caps == FOUND


def test_a_global_cap_lowered_by_someone_else_during_the_lease_stays_lowered(
    shared: Stimulator,
) -> None:
    with _lease(shared):
        # the settings screen, as _apply_cap does: a new global, the pad caps kept
        shared.set_caps(Caps(3.0, dict(shared.caps.pad_caps_ma)))
    assert shared.caps == Caps(3.0, FOUND.pad_caps_ma)  # never back up to the found 5 mA


def test_anodes_that_cannot_be_applied_leave_the_driver_as_found(shared: Stimulator) -> None:
    shared.set_active({47: 1.0})  # someone's pad is on where the subject has an anode
    with pytest.raises(InputError, match="anode"):
        _lease(shared)
    assert shared.caps == FOUND and shared.anodes == FOUND_ANODES


def test_a_lender_that_failed_to_connect_says_why() -> None:
    with pytest.raises(DeviceError, match="cannot open COM9"):
        lease_stimulator(
            Lender(None, error="cannot open COM9"), SUBJECT, (), url=URL, profile=PROFILE
        )
    with pytest.raises(DeviceError, match="did not connect"):
        lease_stimulator(Lender(None), SUBJECT, (), url=URL, profile=PROFILE)


def test_the_lease_waits_for_the_apps_connection() -> None:
    settings = load_settings().model_copy(update={"stimulator": URL, "watchdog_s": 30.0})
    shared = SharedStimulator(settings)
    started = threading.Event()
    seen: list[StimulatorLease] = []

    def take() -> None:
        started.set()
        seen.append(
            lease_stimulator(shared, SUBJECT, SUBJECT_ANODES, url=URL, profile=PROFILE, wait_s=60)
        )

    taker = threading.Thread(target=take)
    taker.start()
    try:
        started.wait()
        assert shared.connect() is not None
        taker.join(60)
        (lease,) = seen
        assert lease.stim is shared.driver and lease.stim.anodes == SUBJECT_ANODES
        lease.release()
        assert shared.driver is not None and shared.driver.anodes == ()
        assert shared.driver.caps == Caps(settings.global_cap_ma)
    finally:
        shared.close()


# -- properties -----------------------------------------------------------------------------

pads = st.integers(1, 64)
amps = st.one_of(st.floats(0, 2), st.floats(0, 11))  # mostly allowed, some above every cap
caps = st.builds(Caps, st.floats(0, 10), st.dictionaries(pads, st.floats(0, 10), max_size=5))
anodes = st.lists(st.integers(40, 64), max_size=3, unique=True).map(lambda a: tuple(sorted(a)))


@given(found=caps, wanted=caps, now=caps)
def test_caps_are_never_looser_than_found_or_wanted(found: Caps, wanted: Caps, now: Caps) -> None:
    applied = applied_caps(found, wanted)
    for pad in range(1, 65):
        assert applied.cap_for(pad) <= wanted.cap_for(pad)
        assert applied.cap_for(pad) <= found.global_cap_ma
    back = restored_caps(found, applied, now)
    assert back.global_cap_ma <= found.global_cap_ma
    assert dict(back.pad_caps_ma) == dict(found.pad_caps_ma)
    if now.global_cap_ma >= applied.global_cap_ma:
        assert back == found  # nobody lowered it meanwhile: exactly what was found
    else:
        assert back.global_cap_ma <= now.global_cap_ma


ops = st.lists(
    st.one_of(
        st.tuples(st.just("set"), st.dictionaries(pads, amps, max_size=6)),
        st.tuples(st.just("pulse"), pads, amps),
        st.tuples(st.just("caps"), caps),
        st.tuples(st.just("stop")),
        st.tuples(st.just("drop")),
        st.tuples(st.just("wait")),
    ),
    max_size=8,
)


@settings(max_examples=30)
@given(
    found=caps,
    found_anodes=anodes,
    subject=caps,
    subject_anodes=anodes,
    ops=ops,
    leave_on=st.booleans(),
    end=st.sampled_from(["normal", "exception", "stop", "drop"]),
    borrowed=st.booleans(),
)
def test_whatever_the_body_does_the_lease_ends_off_and_gives_back_what_it_found(
    found: Caps,
    found_anodes: tuple[int, ...],
    subject: Caps,
    subject_anodes: tuple[int, ...],
    ops: list[tuple],
    leave_on: bool,
    end: str,
    borrowed: bool,
) -> None:
    shared = _open(found, found_anodes)
    limit = PROFILE.limits.amp_max_ma
    try:
        lender = Lender(shared) if borrowed else None
        lease = lease_stimulator(
            lender, subject, subject_anodes, url=URL, profile=PROFILE, clock=ScaledClock(20)
        )
        stim, box = lease.stim, lease.stim.simulator
        assert box is not None and (stim is shared) == borrowed
        in_force = [stim.caps]
        assert all(stim.caps.cap_for(p) <= subject.cap_for(p) for p in range(1, 65))
        mark = len(box.timeline)
        try:
            with lease:
                for op in ops:
                    try:
                        carry_out(stim, op, set_caps=lease.set_caps)
                    except (InputError, DeviceError):
                        continue  # refused in the caller's thread, or stopped: nothing sent
                    if op[0] == "caps":
                        in_force.append(stim.caps)
                dropped = any(op[0] == "drop" for op in ops)
                can = stim.caps.cap_for(1) >= 0.1 and not stim.state.stopped
                if leave_on and can and not dropped:  # a pad on when the body ends
                    stim.set_active({1: 0.1})
                    stim.wait_idle(10)
                    assert box.stimulating() == {1: 0.1}
                if end == "exception":
                    raise RuntimeError("the body crashed")
                if end == "stop":
                    stim.emergency_stop("end", wait=True)
                elif end == "drop" and stim._channel is not None:
                    stim._channel.link.drop()
        except RuntimeError as e:
            assert end == "exception", e
        stim.wait_idle(10)  # anything still on its way has arrived
        assert box.stimulating() == {}
        assert box.violations == []
        for entry in box.timeline[mark:]:  # what the box ran while leased
            for pad, amp in entry.pads.items():
                assert amp <= limit + EPS_MA
                assert amp <= max(c.cap_for(pad) for c in in_force) + EPS_MA
        if borrowed:
            assert stim.state.link != "closed"
            assert shared.caps == found
            assert shared.anodes == found_anodes
        else:
            assert stim.state.link == "closed"
            assert shared.caps == found and shared.anodes == found_anodes
    finally:
        shared.close()


def test_borrow_is_what_the_lease_does_with_a_lender(shared: Stimulator) -> None:
    lease = borrow(shared, SUBJECT, SUBJECT_ANODES)
    assert lease.found is not None and lease.found.caps == FOUND
    lease.release()
    assert shared.caps == FOUND and shared.anodes == FOUND_ANODES


def test_a_lease_being_given_back_leaves_the_driver_under_both_caps_until_it_has(
    shared: Stimulator,
) -> None:
    # While the release waits for the box, the screen under the one that left may hold
    # the driver again: it must stay under the caps it found and under the leaving ones.
    lease = _lease(shared)
    lease.lower_caps_now()
    for pad in range(1, 65):
        assert shared.caps.cap_for(pad) <= min(FOUND.cap_for(pad), SUBJECT.cap_for(pad))
    lease.release()
    assert shared.caps == FOUND  # the release gives back exactly what it found


@settings(max_examples=80, deadline=None)
@given(
    a=st.tuples(st.floats(0, 10), st.dictionaries(st.integers(1, 8), st.floats(0, 10), max_size=4)),
    b=st.tuples(st.floats(0, 10), st.dictionaries(st.integers(1, 8), st.floats(0, 10), max_size=4)),
)
def test_the_lowest_caps_are_under_both_and_no_lower(
    a: tuple[float, dict[int, float]], b: tuple[float, dict[int, float]]
) -> None:
    from psychotact.stim.lease import lowest_caps

    ca, cb = Caps(*a), Caps(*b)
    low = lowest_caps(ca, cb)
    for pad in range(1, 10):
        assert low.cap_for(pad) == min(ca.cap_for(pad), cb.cap_for(pad))
