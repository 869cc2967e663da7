"""A stop holds: no planned command follows its ``stim off``, none that may stimulate is
sent while stopped, and a clean close leaves no "stim off was not acknowledged" warning."""

from __future__ import annotations

from psychotact.stim.clock import VirtualClock
from psychotact.stim.core import may_stimulate
from psychotact.stim.driver import Stimulator, open_stimulator
from psychotact.stim.planner import Step, naive_step, next_step
from psychotact.stim.profile_files import load_profile
from psychotact.stim.safety import Caps

PROFILE = load_profile("tactility64")


def _open() -> tuple[Stimulator, list[str]]:
    stim = open_stimulator(
        "sim://?heartbeat_s=0", PROFILE, Caps(6.0), clock=VirtualClock(), anodes=(47, 48)
    )
    box = stim.simulator
    assert box is not None
    received: list[str] = []
    handle = box.handle

    def record(line: str, now: float) -> list[str]:
        received.append(line.strip())
        return handle(line, now)

    box.handle = record  # type: ignore[method-assign]
    return stim, received


def test_the_naive_planner_closes_without_an_unacknowledged_stop_warning() -> None:
    """The cause of ``bench link``'s five warnings: after the close's stop sequence the
    naive planner selected an empty velec, which "may stimulate", so the acknowledged
    ``stim off`` no longer vouched for a silent box."""
    stim, received = _open()
    warned: list[str] = []
    stim.warn = warned.append
    stim.planner = naive_step
    stim.set_active({1: 1.0, 2: 1.5})
    assert stim.wait_idle(5)
    stim.set_active({})
    assert stim.wait_idle(5)
    stim.close()
    assert warned == []
    off = len(received) - 1 - received[::-1].index("stim off")  # the close's
    assert not any(may_stimulate(line) for line in received[off:])


def test_while_stopped_no_command_that_may_stimulate_is_sent_whatever_the_planner() -> None:
    stim, received = _open()

    def rogue(enc, view, wanted, anodes=(), frequency_hz=None, since=None) -> Step | None:
        if not view.stim_on:  # a buggy planner that always wants stim on
            return Step(enc.stim_on(), view.__class__(view.slots, True, view.frequency_hz))
        return next_step(enc, view, wanted, anodes, frequency_hz, since)

    try:
        stim.set_active({3: 1.0})
        assert stim.wait_idle(5)
        stim.planner = rogue
        start = len(received)
        stim.emergency_stop("test", wait=True)
        stopped_at = received.index("stim off", start)
        assert stim.wait_idle(5)  # idle: the refused command is not "still to send"
        assert stim.simulator.stimulating() == {}
        assert not any(may_stimulate(line) for line in received[stopped_at:])
    finally:
        stim.close()


def test_a_stop_arriving_after_the_staleness_check_still_preempts_the_command() -> None:
    """The writer judges a plan current, then writes it. An emergency stop landing between
    the two must not see its ``stim off`` overtaken by that plan's command."""
    stim, received = _open()
    core = stim.core
    check = core.about_to_send
    fired: list[bool] = []

    def check_then_stop(plan, gen):
        done = check(plan, gen)
        if done is not None and not fired and may_stimulate(plan.step.command.line):
            fired.append(True)
            channel = stim._channel
            if channel.write_lock.locked():
                # Checked under the write lock: a stop now waits for it, and its stim off
                # goes out after this command (the box then stops).
                core.begin_stop("race", stim.clock.now())
            else:
                stim.emergency_stop("race")  # slips in before the write
        return done

    core.about_to_send = check_then_stop  # type: ignore[method-assign]
    start = len(received)
    try:
        stim.set_active({4: 1.0})
        stim.wait_idle(5)
        stim.emergency_stop("after", wait=True)
        assert fired
        first_off = received.index("stim off", start)
        assert not any(may_stimulate(line) for line in received[first_off:]), received[-8:]
        assert stim.simulator.stimulating() == {}
    finally:
        stim.close()
