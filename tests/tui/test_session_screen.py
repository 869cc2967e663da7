"""The session screen: response entry, undo, invalid trials, and no correctness in validation."""

from __future__ import annotations

from pathlib import Path

import pytest
from textual.pilot import Pilot

from psychotact.config import load_settings
from psychotact.model.protocol import PhaseId
from psychotact.session.log import read_rows
from psychotact.session.runner import Stage
from psychotact.session.setup import Request
from psychotact.tui.app import PsychotactApp
from psychotact.tui.screens.session import SessionScreen
from tests.tui.app_steps import held_up, not_held_up, present_until_answerable
from tests.tui.session_app import new_subject, session_app, shown_text, written
from tests.waiting import handled, press_now, until

SPEED = 20  # the screen's session clock (and the sim:// link) run this much faster


_text = shown_text


@pytest.fixture
def subject(data_dir: Path) -> str:
    return new_subject("P1")


def _app(
    subject: str, task: str = "PD", phases=(PhaseId.VALIDATION,), reps: int = 5
) -> PsychotactApp:
    return session_app(subject, SPEED, task=task, phases=phases, reps=reps)


async def _ready(pilot, screen: SessionScreen) -> None:
    assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
    await pilot.press("enter")  # leave the introduction
    assert screen.runner.stage == Stage.READY


async def _present(pilot, screen: SessionScreen) -> None:
    """Space, then the subject's turn (again after a trial a loaded machine held up)."""
    await present_until_answerable(pilot, screen, press=Pilot.press)


async def test_response_keys_write_rows_and_undo_takes_the_last_back(subject: str) -> None:
    app = _app(subject)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        await _ready(pilot, screen)
        assert "Trial 1 of 15" in _text(screen)
        assert "1 70" in _text(screen).replace("[b]", "").replace("[/b]", "")  # the keys are shown
        tsv = screen.prepared.paths.tsv
        await _present(pilot, screen)
        held = len(screen.runner.rows)  # trials a loaded machine held up: presented again
        await pilot.press("2")
        await written(pilot, screen)
        rows = not_held_up(read_rows(tsv)[0])
        assert [(r.trial, r.response, r.response_key) for r in rows] == [(1 + held, "close85", "2")]
        assert rows[0].response_time is not None and rows[0].pads_delivered != "n/a"
        await pilot.press("backspace")  # undo, before the next stimulus
        await written(pilot, screen)
        assert not_held_up(read_rows(tsv)[0]) == []
        assert screen.runner.stage == Stage.RESPONDING
        await pilot.press("3")
        await written(pilot, screen)
        assert [r.response for r in not_held_up(read_rows(tsv)[0])] == ["close100"]
        await _present(pilot, screen)  # Space: the answer stands, the next stimulus plays
        held = sum(map(held_up, screen.runner.rows))
        assert screen.runner.current.trial == 2 + held
        await pilot.press("backspace")  # too late for trial 1: nothing changes
        await written(pilot, screen)
        assert [r.response for r in not_held_up(read_rows(tsv)[0])] == ["close100"]
        dev = screen.stim.simulator
        assert dev is not None and dev.violations == []


async def test_an_invalid_trial_is_logged_and_presented_again_at_the_end(subject: str) -> None:
    app = _app(subject)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        await _present(pilot, screen)
        first = screen.runner.stimulus
        held = len(screen.runner.rows)  # trials 1.. a loaded machine held up: presented again
        await pilot.press("x")
        await written(pilot, screen)
        rows = not_held_up(read_rows(screen.prepared.paths.tsv)[0])
        assert [(r.trial, r.valid, r.response) for r in rows] == [(1 + held, False, None)]
        again = ", ".join(str(t) for t in range(1, held + 2))  # the held up, then this one
        trials = "trial" if held == 0 else "trials"
        shown = f"Trial {held + 2} of 15, then {trials} {again} again"  # the plan's 15
        assert shown in _text(screen), _text(screen)
        assert screen.runner.queues[PhaseId.VALIDATION][-1].stimulus == first


async def test_validation_never_shows_correctness_but_supervised_does(subject: str) -> None:
    app = _app(subject, phases=(PhaseId.SUPERVISED, PhaseId.VALIDATION), reps=2)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        r = screen.runner
        protocol = r.protocol
        seen_feedback = []
        while not r.done:
            if r.stage == Stage.PHASE_DONE:
                text = _text(screen)
                held = sum(map(held_up, r.rows))  # presented again: one presentation more each
                assert f"supervised: {6 + held} presentations, 6 valid" in text, text
                assert "correct" in text
                await pilot.press("enter")
                continue
            phase = r.phase
            await _present(pilot, screen)
            wrong = next(c for c in protocol.classes if c.id != r.stimulus)
            truth = protocol.stim_class(r.stimulus)
            await pilot.press(wrong.key if r.current.trial % 2 else truth.key)
            text = _text(screen)
            if phase == PhaseId.SUPERVISED:
                seen_feedback.append(text)
                assert ("Correct" in text) or (f"Incorrect — it was {truth.label}" in text)
            else:
                for word in ("Correct", "correct", "Incorrect", "it was"):
                    assert word not in text, (word, text)
            await pilot.press("enter")
        assert r.stage == Stage.FINISHED
        assert len(seen_feedback) == 6
        final = _text(screen)
        held = sum(held_up(row) for row in r.rows if row.phase == PhaseId.VALIDATION)
        assert f"validation: {6 + held} presentations, 6 valid" in final, final
        assert "correct" not in final.lower().replace("correctness", "")


async def test_from_the_home_screen_the_form_starts_and_resumes_a_session(subject: str) -> None:
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("t")
        screen = app.screen
        assert isinstance(screen, SessionScreen) and screen.runner is None
        assert "New session 01 of FD for sub-P1" in _text(screen)
        assert not screen.query_one("#setup-resume").display
        screen.query_one("#setup-amplitude").value = "1.2"
        screen.query_one("#setup-phases").value = "val"
        screen.query_one("#setup-repetitions").value = "2"  # a short rehearsal
        await pilot.click("#setup-start")
        # the form goes once the session is prepared (its removal is a later frame's)
        assert await until(pilot, lambda: screen.runner is not None and not screen.query("#setup"))
        assert screen.prepared.amplitudes.override_ma == 1.2
        assert screen.runner.schedule.phase_ids == (PhaseId.VALIDATION,)
        assert screen.runner.schedule.phase(PhaseId.VALIDATION).n_trials == 12
        assert await until(pilot, lambda: screen.deliverer is not None)
        await pilot.press("enter")
        await _present(pilot, screen)
        await pilot.press("escape", "escape")  # the first asks, the second aborts (resumable)
        assert screen.runner.stage == Stage.ABORTED
        await pilot.press("escape")  # back home
        await pilot.press("t")
        again = app.screen
        assert isinstance(again, SessionScreen) and again is not screen
        assert await until(pilot, lambda: again.query_one("#setup-resume").display)
        assert "ses-01 has an unfinished FD session" in _text(again)
        assert "Resume session 01 of FD for sub-P1, or start new session 02" in _text(again)
        await pilot.click("#setup-resume")
        assert await until(pilot, lambda: again.prepared is not None)  # prepared on a worker
        assert again.prepared is not None and again.prepared.resumed is not None
        assert again.prepared.resumed.kind == "aborted"
        assert again.prepared.paths.label == "ses-01"
        # the aborted trial kept its row (valid=0, interrupted=1) and is presented again last
        (aborted,) = not_held_up(again.runner.rows)  # and any a loaded machine held up before
        held = len(again.runner.rows) - 1
        assert aborted.interrupted and not aborted.valid and aborted.pads_delivered != "n/a"
        assert again.runner.current.trial == 2 + held
        assert again.runner.queues[PhaseId.VALIDATION][-1].requeued_from == 1 + held
        await pilot.press("escape", "escape", "escape")
        await pilot.press("t")
        third = app.screen
        await pilot.click("#setup-start")
        assert "no calibration" in _text(third)  # said on the form, nothing started
        assert "--amplitude" not in _text(third) and "give an amplitude (mA)" in _text(third)
        assert third.prepared is None
        third.query_one("#setup-amplitude").value = "1.0"
        # a button ignores clicks during its pressed animation
        start = third.query_one("#setup-start")
        assert await until(pilot, lambda: not start.has_class("-active"))
        await pilot.click("#setup-start")  # started, left before any stimulus: removed again
        # prepared on a worker: under 4 burners the picture was taken before it was done
        assert await until(pilot, lambda: third.prepared is not None), _text(third)
        assert third.prepared.paths.label == "ses-02"
        folder = third.prepared.paths.folder
        await pilot.press("escape")
        # closed after its devices, which the app's releases' thread gives back
        assert await until(pilot, lambda: not folder.exists())


async def test_f12_mid_stimulus_stops_the_device_and_a_rearms(subject: str) -> None:
    req = Request(
        subject=subject,
        task="FD",
        phases=(PhaseId.VALIDATION,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req))  # real time
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        assert screen.stim is app.stimulator  # the app's shared connection
        dev = screen.stim.simulator
        # not Pilot.press: it waits up to ~2 s for idle, and the stimulus may be over by then
        await press_now(pilot, "space")
        assert await until(pilot, lambda: bool(dev.stimulating()))
        await press_now(pilot, "f12")
        assert await until(pilot, lambda: not dev.stimulating())
        assert "STOPPED" in _text(screen)
        # paused once the stimulus's row is settled: when the stop has drained the replies
        assert await until(pilot, lambda: screen.runner.stage == Stage.PAUSED)
        await pilot.press("space")  # nothing starts while stopped
        assert await handled(pilot)
        assert not dev.stimulating() and screen.runner.stage == Stage.PAUSED
        # Re-arm and continue: the stopped stimulus was felt, so it kept its row (valid=0,
        # interrupted=1) and comes again at the end of the phase; the next trial is next.
        await pilot.press("p")  # not a rearm (issue 24, item 17): it says which key is
        assert await handled(pilot)
        assert screen.stopped and "a rearms" in _text(screen)
        await pilot.press("a")
        # the rearm's wait is a worker's: until it has ended
        assert await until(pilot, lambda: screen.runner.stage == Stage.READY), _text(screen)
        assert screen.runner.current.trial == 2
        (stopped,) = screen.runner.rows
        assert stopped.trial == 1 and stopped.interrupted and not stopped.valid
        await _present(pilot, screen)
        assert dev.violations == []
        await written(pilot, screen)
        journal = screen.prepared.paths.journal.read_text()
        assert '"emergency_stop"' in journal


async def test_a_response_key_that_clashes_with_a_control_key_is_refused(
    subject: str,
    tmp_path: Path,
    repo_root: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import shutil

    folder = tmp_path / "protocols"
    shutil.copytree(repo_root / "protocols", folder)
    fd = folder / "fd.toml"
    fd.write_text(fd.read_text().replace('key = "1"', 'key = "r"', 1))
    monkeypatch.setenv("PSYCHOTACT_PROTOCOLS_DIR", str(folder))
    app = _app(subject, task="FD")
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.pause()
        screen = app.screen
        assert screen.prepared is None and "control keys" in _text(screen)


async def test_familiarization_needs_no_answer_and_shows_the_live_view(subject: str) -> None:
    app = _app(subject, phases=(PhaseId.FAMILIARIZATION,), reps=1)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        assert screen.query_one("#familiarization-view").display
        assert "Answers:" not in _text(screen)  # issue 31: nothing is asked, no answer keys
        await _present(pilot, screen)
        held = len(screen.runner.rows)  # trials a loaded machine held up: presented again
        await pilot.press(screen.runner.protocol.classes[0].key)  # issue 31: logged a guess
        assert await until(pilot, lambda: "asks no answer" in _text(screen)), _text(screen)
        assert screen.runner.stage == Stage.RESPONDING
        await _present(pilot, screen)  # Space moves on: the first row has no answer
        await written(pilot, screen)
        rows = not_held_up(read_rows(screen.prepared.paths.tsv)[0])
        assert [(r.trial, r.response, r.correct) for r in rows] == [(1 + held, None, None)]


def _fd_request(subject: str) -> Request:
    return Request(
        subject=subject,
        task="FD",
        phases=(PhaseId.VALIDATION,),
        source="pads",
        amplitude_ma=1.5,
        seed=4,
        repetitions=1,
    )


def _footer_keys(app: PsychotactApp) -> dict[str, str]:
    return {
        key: b.binding.description
        for key, b in app.screen.active_bindings.items()
        if b.binding.show and b.enabled
    }


async def test_a_watchdog_stop_names_its_way_out_and_a_rearms(subject: str) -> None:
    """Defect 2: "rearm first" with no rearm key; only an unmentioned p p worked."""
    req = _fd_request(subject)
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req))  # real time
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        assert "a" not in _footer_keys(app)  # offered only while it is needed
        app.stimulator.emergency_stop(reason="no UI heartbeat for 1 s")  # what the watchdog does
        assert await until(pilot, lambda: "a rearms" in _text(screen))
        assert "REARM" in _footer_keys(app)["a"]
        text = _text(screen)
        assert "STOPPED (no UI heartbeat for 1 s)" in text and "a rearms" in text
        dev = screen.stim.simulator
        await pilot.press("space")  # nothing starts, and the screen says why
        assert await handled(pilot)
        assert screen.runner.stage == Stage.READY and not dev.stimulating()
        await pilot.press("a")  # the rearm's wait is a worker's: until it has ended
        assert await until(pilot, lambda: not screen.stopped), _text(screen)
        assert not screen.stim.state.stopped
        assert "STOPPED" not in str(screen.query_one("#prompt").content)
        assert await until(pilot, lambda: "a" not in _footer_keys(app))
        await _present(pilot, screen)
        assert dev.violations == []


async def test_f12_names_the_rearm_key(subject: str) -> None:
    req = _fd_request(subject)
    app = PsychotactApp(load_settings(), start=lambda app: SessionScreen(app, req))
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        await pilot.press("f12")
        assert await until(pilot, lambda: "a rearms and continues" in _text(screen))
        assert "a" in _footer_keys(app)
        await pilot.press("a")  # the rearm's wait is a worker's: until it has ended
        assert await until(pilot, lambda: not screen.stopped), _text(screen)
        assert screen.runner.stage == Stage.READY and not screen.stim.state.stopped


async def test_the_screen_shows_connecting_and_presents_only_when_ready(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Defect 3: Space before the link was up said "not ready", and the line stayed."""
    import threading

    from psychotact.tui.screens import session as session_screen

    release = threading.Event()
    real_open = session_screen.open_devices

    def slow_open(*args, **kwargs):
        release.wait(30)
        return real_open(*args, **kwargs)

    monkeypatch.setattr(session_screen, "open_devices", slow_open)
    app = _app(subject)
    async with app.run_test(size=(160, 50)) as pilot:
        screen = app.screen
        # The session is prepared on a worker: until then Enter does nothing, and Space
        # then begins the phase (it leaves the introduction) instead of saying "not
        # ready". Enter at once passed only while the prepare won that race (by 0.09 s in
        # a whole-file run at load 11); it lost in a fresh worktree's first run, and always
        # with the prepare 2 s slower.
        assert await until(pilot, lambda: screen.runner is not None), _text(screen)
        await pilot.press("enter")  # leave the introduction
        assert await until(pilot, lambda: screen.runner.stage == Stage.READY), _text(screen)
        assert await until(pilot, lambda: "connecting to the stimulator" in _text(screen))
        await pilot.press("space")
        # The answer to the key is a line, once the screen has drawn it (never after a
        # fixed pause: the CI failed on `pause(0.05)` under load).
        assert await until(pilot, lambda: "Space presents once it is ready" in _text(screen)), (
            _text(screen)
        )
        assert screen.runner.stage == Stage.READY  # nothing presented
        release.set()
        assert await until(pilot, lambda: screen.deliverer is not None)
        assert await until(pilot, lambda: "connecting" not in _text(screen))
        assert "ready" not in str(screen.query_one("#prompt").content)
        await _present(pilot, screen)


async def test_cancel_leaves_the_set_up_form(subject: str) -> None:
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("t")
        assert isinstance(app.screen, SessionScreen)
        await pilot.click("#setup-cancel")
        assert not isinstance(app.screen, SessionScreen)


async def test_a_session_resumed_under_a_latched_stop_says_so_at_once(subject: str) -> None:
    """It said "resumed" and "Space: present" until Space; only then "STOPPED ...: a rearms"."""
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("t")
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        screen.query_one("#setup-amplitude").value = "1.0"
        screen.query_one("#setup-phases").value = "val"
        screen.query_one("#setup-repetitions").value = "1"
        await pilot.click("#setup-start")
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        await pilot.press("enter")
        await _present(pilot, screen)
        await pilot.press("escape", "escape")
        assert await until(pilot, lambda: screen.runner.stage == Stage.ABORTED)
        await pilot.press("escape")  # home
        await pilot.press("f12")
        assert await until(pilot, lambda: app.stimulator.state.stopped)
        await pilot.press("t")
        again = app.screen
        assert isinstance(again, SessionScreen) and again is not screen
        assert await until(pilot, lambda: again.query_one("#setup-resume").display)
        await pilot.click("#setup-resume")
        assert await until(pilot, lambda: again.deliverer is not None), _text(again)
        assert await until(pilot, lambda: "a rearms" in _text(again)), _text(again)


async def test_the_elapsed_time_counts_from_the_session_not_from_the_set_up_form(
    subject: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 31 (found walking the tour): the introduction read "elapsed 0:00:25", the
    time spent on the set-up form; the session's elapsed time starts with the session."""
    import time as real_time

    from psychotact.tui.screens import session_view

    class Clock:  # the screen's elapsed line reads this; everything else real time
        offset = 0.0

        @classmethod
        def monotonic(cls) -> float:
            return real_time.monotonic() + cls.offset

    monkeypatch.setattr(session_view, "time", Clock)
    app = PsychotactApp(load_settings())
    async with app.run_test(size=(160, 50)) as pilot:
        await pilot.press("t")
        screen = app.screen
        assert isinstance(screen, SessionScreen) and screen.runner is None
        screen.query_one("#setup-amplitude").value = "1.2"
        Clock.offset = 25 * 60.0  # 25 minutes on the form
        await pilot.click("#setup-start")
        assert await until(pilot, lambda: screen.runner is not None and not screen.query("#setup"))
        screen._refresh()
        (line,) = [t for t in _text(screen).splitlines() if t.startswith("elapsed")]
        assert line.startswith("elapsed 0:00:"), line


async def test_the_footer_offers_only_the_keys_the_stage_can_use(subject: str) -> None:
    """Issue 31 (found walking the tour): in the introduction and at a phase's end the footer
    offered Undo, Repeat, Invalid and Pause, which do nothing there; in familiarization, Undo
    (it takes no answer)."""

    def offered(screen: SessionScreen) -> set[str]:
        shown = screen.active_bindings
        actions = {"present", "next", "undo", "repeat", "invalid", "pause"}
        return {a for k, b in shown.items() if b.enabled and (a := b.binding.action) in actions}

    app = _app(subject, task="FD", phases=(PhaseId.FAMILIARIZATION, PhaseId.VALIDATION), reps=1)
    async with app.run_test(size=(100, 30)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None)
        assert screen.runner.stage == Stage.INTRODUCTION
        assert offered(screen) == {"present", "next"}
        await pilot.press("enter")
        assert await until(
            pilot, lambda: offered(screen) == {"present", "next", "repeat", "invalid", "pause"}
        ), offered(screen)
        r = screen.runner
        k = 0
        while k < r.trial_total:  # the plan's, and any a loaded machine held up
            await _present(pilot, screen)
            held = sum(held_up(row) for row in r.rows if row.trial > k)
            assert r.current.trial == k + 1 + held  # Space went on to the next trial
            k = r.current.trial
        await pilot.press("enter")
        assert await until(pilot, lambda: r.stage == Stage.PHASE_DONE)
        assert await until(pilot, lambda: offered(screen) == {"present", "next"}), offered(screen)


async def test_after_the_session_escape_reads_back_not_abort(subject: str) -> None:
    """Issue 31 (found walking the tour): after an abort or the end the footer still read
    'esc Back / abort', with nothing left to abort; Escape still goes back."""

    def escape_says(screen: SessionScreen) -> str:
        b = screen.active_bindings.get("escape")
        return b.binding.description if b is not None and b.enabled else ""

    app = _app(subject, task="FD", reps=1)
    async with app.run_test(size=(100, 30)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        await _ready(pilot, screen)
        assert escape_says(screen) == "Back / abort"
        await _present(pilot, screen)
        await pilot.press("escape", "escape")  # the first asks, the second aborts
        assert await until(pilot, lambda: screen.runner.stage == Stage.ABORTED)
        assert await until(pilot, lambda: escape_says(screen) == "Back"), escape_says(screen)
        await pilot.press("escape")
        assert await until(pilot, lambda: app.screen is not screen)


async def test_after_a_resume_the_trial_line_counts_the_plan_s_trials(subject: str) -> None:
    """Issue 31's walk: after a resume the line read "Trial 2 of 31" for a plan of 30, the
    aborted trial's second presentation counted as one more trial of the plan. The line
    is in the plan's numbers, says which trial comes again, and when it does, that it is
    the plan's trial it repeats (with the number the log gives it)."""
    from psychotact.session.setup import prepare

    p = prepare(_fd_request(subject), load_settings())  # FD validation: 6 trials
    r, rec = p.runner, p.recorder
    rec.apply(r.begin())
    rec.apply(r.deliver())
    r.delivered(0.0, 1.0)
    rec.apply(r.abort())  # the first trial went out unanswered: logged invalid, kept
    p.close()
    request = Request(subject=subject, task="FD", resume=True)
    app = PsychotactApp(load_settings(), start=lambda a: SessionScreen(a, request, speed=SPEED))
    async with app.run_test(size=(100, 30)) as pilot:
        screen = app.screen
        assert isinstance(screen, SessionScreen)
        assert await until(pilot, lambda: screen.deliverer is not None), _text(screen)
        runner = screen.runner
        assert runner.current.trial == 2
        assert "Trial 2 of 6, then trial 1 again" in _text(screen), _text(screen)
        while runner.current.trial <= 6:
            await _present(pilot, screen)
            await pilot.press(runner.protocol.classes[0].key)
            assert await until(pilot, lambda: runner.stage == Stage.ANSWERED)
            await pilot.press("enter")  # the next trial, not presented yet
        assert runner.stage == Stage.READY
        assert "Trial 1 of 6 again (logged as trial 7)" in _text(screen), _text(screen)
        # trials a loaded machine held up come again after it, in the plan's numbers
        again = [row.scheduled_trial for row in runner.rows if held_up(row)]
        if not again:
            assert ", then" not in _text(screen)
        elif len(again) > 3:
            assert f", then {len(again)} trials again" in _text(screen), _text(screen)
        else:
            trials = "trial" if len(again) == 1 else "trials"
            then = f", then {trials} {', '.join(map(str, again))} again"
            assert then in _text(screen), _text(screen)
        await _present(pilot, screen)
        await pilot.press(runner.protocol.classes[0].key)
        assert await until(pilot, lambda: runner.stage == Stage.ANSWERED)
        while runner.current.trial < runner.trial_total:  # those held up, presented again
            assert "Space: next stimulus" in _text(screen), _text(screen)
            await pilot.press("enter")
            await _present(pilot, screen)
            await pilot.press(runner.protocol.classes[0].key)
            assert await until(pilot, lambda: runner.stage == Stage.ANSWERED)
        assert "Space: end the session" in _text(screen), _text(screen)  # not "next stimulus"


async def test_familiarization_says_what_space_and_enter_do_and_when_they_end_it(
    subject: str,
) -> None:
    """Issue 31's walk: familiarization said "Space: next stimulus   Enter: next" (two
    keys, no difference said), and on the phase's last trial Space ended the phase."""
    app = _app(subject, task="FD", phases=(PhaseId.FAMILIARIZATION,), reps=1)
    async with app.run_test(size=(100, 30)) as pilot:
        screen = app.screen
        await _ready(pilot, screen)
        runner = screen.runner
        await _present(pilot, screen)
        held = len(runner.rows)  # trials a loaded machine held up: presented again
        assert "Space: next stimulus now   Enter: next trial, not presented" in _text(screen)
        await pilot.press("enter")  # on to trial 2, nothing presented
        assert runner.stage == Stage.READY and runner.current.trial == 2 + held
        while runner.current.trial < len(runner.queues[PhaseId.FAMILIARIZATION]):
            await _present(pilot, screen)
            await pilot.press("enter")
        await _present(pilot, screen)
        # the last trial (one held up just now is presented again: then that one is last)
        assert runner.current.trial == len(runner.queues[PhaseId.FAMILIARIZATION])
        assert "Space or Enter: end the session (its last trial)" in _text(screen), _text(screen)
        assert "next stimulus" not in _text(screen)
        await pilot.press("space")
        assert await until(pilot, lambda: runner.stage == Stage.FINISHED)
