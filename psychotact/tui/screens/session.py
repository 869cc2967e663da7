"""The study session screen: what the experimenter sees while the subject sits back to the hand.

Task, phase, trial n of N with a progress bar, the class to apply and its
instruction, the response keys, the supervised feedback line (never anything
about correctness in validation), elapsed time, stimulator and e-skin status;
in familiarization, the live view of sensor and pad activity for the subject.
The screen only drives the pure :class:`SessionRunner` and carries out its
effects; stimuli are played in a worker thread through the stimulator driver.
"""

from __future__ import annotations

import dataclasses
import re
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

from rich.markup import escape
from textual import work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.events import Key
from textual.widgets import Button, Header, Input, Label, ProgressBar, Select, Static

from psychotact.errors import InputError, PsychotactError
from psychotact.files.protocols import protocol_for, task_id
from psychotact.model.protocol import PhaseId, StimClass, TaskId
from psychotact.session.devices import SessionDevices, open_devices
from psychotact.session.headless import SessionClock, start_time
from psychotact.session.plan import StimulusPlan, expected_pads, pad_list
from psychotact.session.recording import SessionRecording, open_recording
from psychotact.session.runner import Effect, SessionFinished, SessionRunner, Stage
from psychotact.session.schedule import parse_phases
from psychotact.session.setup import Prepared, Request, prepare
from psychotact.session.sources import StimulusSource
from psychotact.session.stimulus import Deliverer, Delivery
from psychotact.session.view import keys_line, session_summary, trial_view
from psychotact.subjectview.feed import SubjectFeed, open_feed
from psychotact.subjectview.model import Live
from psychotact.tui.base import AppScreen
from psychotact.tui.widgets.footer import StopFooter
from psychotact.tui.widgets.live_view import LiveView

if TYPE_CHECKING:
    from psychotact.stim.driver import Stimulator
    from psychotact.tui.base import BaseApp

SESSION_PARTS = (
    "#trial-panel",
    "#class-panel",
    "#prompt",
    "#feedback",
    "#keys",
    "#status",
    "#summary",
    "#familiarization-view",
)
# The core's messages name command-line options; the screen says what to do on the screen.
SCREEN_WORDS = (
    (
        re.compile(r"run `psychotact calibrate --subject \S+` first"),
        "calibrate first (c on the dashboard)",
    ),
    (re.compile(r"give --amplitude MA"), "give an amplitude (mA) in the set-up"),
    (re.compile(r"--amplitude (\S+) mA"), r"the amplitude \1 mA"),
    (
        re.compile(r"\(psychotact session --subject \S+ --task \S+, without --resume: "),
        "(New session: ",
    ),
    (re.compile(r"use --resume to continue it"), "Resume continues it"),
    (re.compile(r"resume with --resume"), "Resume continues it later"),
    (re.compile(r"\s*\(or lower --speed\)"), ""),
)


def screen_words(text: str) -> str:
    for pattern, words in SCREEN_WORDS:
        text = pattern.sub(words, text)
    return text


SESSION_ACTIONS = {"present", "next", "undo", "repeat", "invalid", "pause"}
CONTROL_KEYS = {
    "space",
    "enter",
    "backspace",
    "r",
    "x",
    "p",
    "a",
    "escape",
    "f12",
    "question_mark",
}


class SessionScreen(AppScreen[None]):
    DEFAULT_CSS = """
    SessionScreen #prompt { padding: 0 1; }
    SessionScreen #feedback { padding: 0 1; color: $warning; }
    SessionScreen #summary { height: auto; }
    SessionScreen #setup-grid { grid-size: 2; grid-columns: 16 1fr; grid-rows: 3; height: auto; }
    SessionScreen #setup-grid Label { padding: 1 0 0 0; }
    SessionScreen #setup-buttons { height: auto; }
    SessionScreen #setup-buttons Button { margin: 0 1 0 0; }
    """
    BINDINGS = [
        # first: while shown (only after a stop) it is never the one cut off
        Binding("a", "rearm", "REARM after stop"),
        Binding("space", "present", "Present"),
        Binding("enter", "next", "Next"),
        Binding("backspace", "undo", "Undo"),
        Binding("r", "repeat", "Repeat"),
        Binding("x", "invalid", "Invalid"),
        Binding("p", "pause", "Pause"),
        Binding("escape", "leave", "Back / abort"),
    ]

    def __init__(self, app: BaseApp, request: Request | None = None, *, speed: float = 1.0) -> None:
        super().__init__(app)
        self.request = request  # None: the set-up form asks first
        self.speed = speed
        self.prepared: Prepared | None = None
        self.error: str | None = None
        self.message = ""
        # While this holds, the message stands; then it goes (None: until the runner moves on).
        self._message_holds: Callable[[], bool] = lambda: True
        self.connection = "not started"  # connecting | ready | failed: why
        self._connect_started = 0.0
        self._shown_stopped = False
        self.stim: Stimulator | None = None
        self.devices: SessionDevices | None = None
        self.deliverer: Deliverer | None = None
        self.recording: SessionRecording | None = None
        self.source: StimulusSource | None = None
        self.clock = SessionClock()
        self._cancel = threading.Event()
        self._plan: StimulusPlan | None = None
        self._plan_onset = 0.0
        self._abort_armed = False
        self._abort_after_delivery = False
        self._presented = 0
        self._started = time.monotonic()
        self.feed: SubjectFeed | None = None  # the subject's own screen, if one attaches

    # --- messages ---------------------------------------------------------------------------
    def say(self, text: str, holds: Callable[[], bool] | None = None) -> None:
        """Show ``text`` while ``holds()``; by default until the trial or its stage changes."""
        self.message = text
        if holds is None:
            r = self.runner
            moment = (r.stage, r.current.trial if r and r.current else None) if r else None
            presented = self._presented

            def holds() -> bool:
                now = self.runner
                at = (now.stage, now.current.trial if now.current else None) if now else None
                return at == moment and self._presented == presented

        self._message_holds = holds

    def _current_message(self) -> str:
        if self.message and not self._message_holds():
            self.message = ""
        return self.message

    @property
    def stopped(self) -> bool:
        """The stimulator refuses to stimulate until someone rearms it."""
        return self.stim is not None and self.stim.state.stopped

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "rearm":
            return self.stopped  # the footer offers it exactly while it is needed
        if action in SESSION_ACTIONS:
            return self.runner is not None  # not on the set-up form
        return True

    # --- layout ---------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Header()
        if self.request is None:
            yield from self._setup_form()
        with Vertical(classes="panel", id="trial-panel"):
            yield Static(id="task", classes="title")
            yield Static(id="trial")
            yield ProgressBar(id="progress", show_eta=False)
        with Vertical(classes="panel", id="class-panel"):
            yield Static(id="apply", classes="title")
            yield Static(id="instruction")
        yield Static(id="prompt")
        yield Static(id="feedback", classes="title")
        yield Static(id="keys", classes="muted")
        yield Static(id="status", classes="muted")
        yield Static(id="summary", classes="panel")
        yield LiveView(self._live_contacts, self._live_pads, id="familiarization-view")
        yield StopFooter()

    def _setup_form(self) -> ComposeResult:
        task = self.papp.selected_task or TaskId.FD
        with Vertical(classes="panel", id="setup"):
            yield Static(id="setup-title", classes="title")
            yield Static(id="setup-note", classes="warning")
            with Grid(id="setup-grid"):
                yield Label("task")
                yield Select(
                    [(f"{t.value}: {protocol_for(t).name}", t) for t in TaskId],
                    value=task,
                    allow_blank=False,
                    id="setup-task",
                )
                yield Label("phases")
                yield Input(
                    placeholder="all: familiarization,supervised,validation (or e.g. val)",
                    id="setup-phases",
                )
                yield Label("stimuli from")
                yield Select(
                    [(n, n) for n in ("sim-hand", "pads", "live")],
                    value="sim-hand",
                    allow_blank=False,
                    id="setup-source",
                )
                yield Label("amplitude (mA)")
                yield Input(
                    placeholder="one for every pad; only without a calibration",
                    id="setup-amplitude",
                )
                yield Label("seed")
                yield Input(placeholder="a new one, recorded", id="setup-seed")
                yield Label("repetitions")
                yield Input(
                    placeholder="per class and phase: the protocol's (5); fewer for a rehearsal",
                    id="setup-repetitions",
                )
            with Horizontal(id="setup-buttons"):
                yield Button("Resume", id="setup-resume", variant="primary")
                yield Button("New session", id="setup-start", variant="primary")
                yield Button("Cancel", id="setup-cancel")
            yield Static(id="setup-error", classes="error")

    def on_select_changed(self, event: Select.Changed) -> None:
        if event.select.id == "setup-task":
            self._note_unfinished()

    def _note_unfinished(self) -> None:
        """Title, note and buttons: resume the unfinished session, or which one a new run gets."""
        from datetime import date

        from psychotact.dashboard import resumable_sessions
        from psychotact.session.paths import session_for_new_run

        subject, task = self.papp.selected_subject, self._chosen_task()
        title = self.query_one("#setup-title", Static)
        resume = self.query_one("#setup-resume", Button)
        start = self.query_one("#setup-start", Button)
        if not subject:
            title.update("[red]no subject selected: pick one on the home screen[/red]")
            resume.display = start.display = False
            return
        folder = self.papp.store.folder(subject)
        found = resumable_sessions(folder, subject, task)
        new = session_for_new_run(folder, subject, task, date.today())
        number = new.label.removeprefix("ses-")
        start.label = f"New session {number}"
        resume.display = bool(found)
        start.variant = "default" if found else "primary"
        if found:
            old = found[0].label.removeprefix("ses-")
            resume.label = f"Resume session {old}"
            title.update(
                f"Resume session {old} of {task.value} for sub-{escape(subject)}, "
                f"or start new session {number}"
            )
            self.query_one("#setup-note", Static).update(
                f"{found[0].label} has an unfinished {task.value} session: Resume continues it "
                "where it stopped (with its own phases, seed and stimuli)"
            )
        else:
            title.update(f"New session {number} of {task.value} for sub-{escape(subject)}")
            self.query_one("#setup-note", Static).update("")

    def _chosen_task(self) -> TaskId:
        task = self.query_one("#setup-task", Select).selection
        assert isinstance(task, TaskId)  # the select has no blank: always one of the tasks
        return task

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "setup-cancel":
            self.papp.pop_screen()
            return
        if event.button.id not in ("setup-start", "setup-resume"):
            return
        value = lambda wid: self.query_one(wid, Input).value.strip()  # noqa: E731
        try:
            amplitude, seed = value("#setup-amplitude"), value("#setup-seed")
            reps = value("#setup-repetitions")
            self.request = Request(
                subject=self.papp.selected_subject or "",
                task=self._chosen_task().value,
                phases=parse_phases(value("#setup-phases")) if value("#setup-phases") else None,
                source=None
                if event.button.id == "setup-resume"
                else self.query_one("#setup-source", Select).selection,
                amplitude_ma=_number(float, amplitude, "amplitude"),
                seed=_number(int, seed, "seed"),
                repetitions=_number(int, reps, "repetitions"),
                resume=event.button.id == "setup-resume",
            )
        except PsychotactError as e:
            self.query_one("#setup-error", Static).update(escape(screen_words(str(e))))
            return
        self._start()

    def on_mount(self) -> None:
        if self.request is None:
            for wid in SESSION_PARTS:
                self.query_one(wid).display = False
            self._note_unfinished()
            # Enter starts (or resumes) at once; Tab / Shift+Tab reach the fields.
            resume = self.query_one("#setup-resume", Button)
            (resume if resume.display else self.query_one("#setup-start", Button)).focus()
            return
        self._start()

    def _start(self) -> None:
        assert self.request is not None
        try:
            if not self.request.subject:
                raise InputError("no subject selected: pick one on the home screen")
            protocol = protocol_for(task_id(self.request.task))
            clash = sorted({c.key for c in protocol.classes} & CONTROL_KEYS)
            if clash:
                raise InputError(
                    f"response key(s) {', '.join(clash)} are the screen's control keys "
                    "(r repeat, x invalid, p pause): choose others in the protocol file"
                )
            self.prepared = prepare(self.request, self.papp.settings)
        except PsychotactError as e:
            if self.request is not None and self.query("#setup"):
                self.query_one("#setup-error", Static).update(escape(screen_words(str(e))))
                return
            self.error = screen_words(str(e))
            self._refresh()
            return
        for form in self.query("#setup"):
            form.remove()
        for wid in SESSION_PARTS:
            self.query_one(wid).display = wid not in ("#summary", "#familiarization-view")
        p = self.prepared
        if self.request.resume and p.resumed is not None:
            presented = self._presented
            self.say(
                "resumed"
                + (": the interrupted trial is presented again" if p.resumed.during_trial else ""),
                # until the first stimulus after the resume has been presented; a stop
                # latched before the resume is said instead (it hid it until Space)
                lambda: (
                    not self.stopped
                    and (
                        self._presented == presented
                        or (self._presented == presented + 1 and p.runner.stage == Stage.DELIVERING)
                    )
                ),
            )
        self.clock = SessionClock(start_time(p, self.speed), self.speed)
        p.recorder.start_clock(self.clock, lsl=p.lsl_clock)
        self.query_one(LiveView).mapping = p.mapping
        self.feed = open_feed(p, self.papp.settings.data_dir, lambda: self.clock.now(), self._seen)
        self.papp.stop_handlers.append(self._emergency)
        self.connection, self._connect_started = "connecting", time.monotonic()
        self._connect()
        self.set_interval(0.2, self._beat)
        self.refresh_bindings()  # the session's keys, now that there is a session
        self._refresh()

    def on_unmount(self) -> None:
        if self._emergency in self.papp.stop_handlers:
            self.papp.stop_handlers.remove(self._emergency)
        self._cancel.set()
        if self.devices is not None:
            self.devices.close()
        if self.recording is not None:
            self.recording.close()  # after the source's reader stopped and the pads went off
        if self.feed is not None:
            self.feed.close()
        if self.prepared is not None:
            self.prepared.recorder.discard_if_empty()  # never presented: as if never started
            self.prepared.close()

    @work(thread=True, exit_on_error=False, group="stim", exclusive=True)
    def _connect(self) -> None:
        p = self.prepared
        assert p is not None
        try:
            # The app's connection in real time; an own one gets a watchdog (this screen beats).
            devices = open_devices(
                p,
                self.papp.settings,
                self.clock,
                self.speed,
                shared=self.papp.stimulators,
                watchdog_s=self.papp.settings.watchdog_s * self.speed,
            )
            try:
                self.recording = open_recording(p, self.clock, devices)
            except BaseException:
                devices.close()
                raise
        except Exception as e:  # whatever it was, the screen must not stay "connecting"
            why = str(e) if isinstance(e, PsychotactError) else f"{type(e).__name__}: {e}"
            self.connection = f"failed: {why}"
            return
        self.devices = devices
        self.source, self.deliverer, self.stim = devices.source, devices.deliverer, devices.stim
        self.connection = "ready"

    # --- effects ----------------------------------------------------------------------------
    def _apply(self, effects: list[Effect]) -> None:
        p = self.prepared
        if p is None:
            return
        try:
            p.recorder.apply(effects)
        except PsychotactError as e:  # a file that cannot be written: stop, go no further
            self._cancel.set()
            if self.stim is not None:
                self.stim.emergency_stop(reason="the session's files cannot be written")
            p.runner.abort()  # not recorded: the files are what failed
            self.error = screen_words(str(e))
            self._refresh()
            return
        for effect in effects:
            if isinstance(effect, SessionFinished):
                self.say(
                    escape(f"{effect.status}: {len(p.runner.rows)} rows in {p.paths.tsv}"),
                    lambda: True,
                )
        self._refresh()

    # --- actions ----------------------------------------------------------------------------
    @property
    def runner(self) -> SessionRunner | None:
        return self.prepared.runner if self.prepared else None

    def action_present(self) -> None:
        r = self.runner
        if r is None:
            return
        if r.stage in (Stage.INTRODUCTION, Stage.PHASE_DONE):
            self._apply(r.begin())
            return
        if r.stage == Stage.ANSWERED or (
            r.stage == Stage.RESPONDING and r.phase == PhaseId.FAMILIARIZATION
        ):
            self._apply(r.next())  # the answer stands once the next stimulus starts
        if r.stage != Stage.READY:
            return
        if self.deliverer is None or self.source is None:
            self.say(
                f"[yellow]{escape(self._connection_text())}: Space presents once it is ready"
                "[/yellow]",
                lambda: self.deliverer is None,
            )
            self._refresh()
            return
        if self.stopped:
            self._say_stopped()
            self._refresh()
            return
        self._start_delivery(r.deliver())

    def action_repeat(self) -> None:
        r = self.runner
        if r is not None and self.deliverer is not None:
            if self.stopped:
                self._say_stopped()
                self._refresh()
                return
            self._start_delivery(r.repeat())

    def _say_stopped(self) -> None:
        reason = self.stim.state.stop_reason if self.stim is not None else None
        self.say(
            f"[b red]STOPPED ({escape(str(reason))})[/b red]: nothing is presented until "
            "you rearm: a",
            lambda: self.stopped,
        )

    def _connection_text(self) -> str:
        if self.connection == "connecting":
            waited = int(time.monotonic() - self._connect_started)
            app_state = self.papp.stimulator_label if self.speed == 1.0 else ""
            return (
                f"connecting to the stimulator ({waited} s){'; ' + app_state if app_state else ''}"
            )
        if self.connection.startswith("failed"):
            return f"stimulator {self.connection}; Escape, check it on the stimulator console (s), try again"
        return "stimulator ready"

    def _start_delivery(self, effects: list[Effect]) -> None:
        runner = self.runner
        if not effects or runner is None:
            return
        self._presented += 1
        self._apply(effects)
        self._cancel.clear()
        self._deliver(runner.protocol.stim_class(runner.stimulus or ""))

    def _planned(self, plan: StimulusPlan) -> None:
        self._plan, self._plan_onset = plan, self.clock.now()

    @work(thread=True, exit_on_error=False, group="deliver", exclusive=True)
    def _deliver(self, stim_class: StimClass) -> None:
        p, deliverer, source = self.prepared, self.deliverer, self.source
        assert p is not None and deliverer is not None and source is not None
        expected = expected_pads(stim_class, p.mapping)
        try:
            delivery = source.present(
                deliverer, stim_class, expected, self._cancel.is_set, on_plan=self._planned
            )
        except PsychotactError as e:
            delivery = Delivery(self.clock.now(), self.clock.now(), (), expected, str(e))
        finally:
            self._plan = None
        if self.recording is not None:
            try:
                self.recording.presented(delivery, source)
            except (PsychotactError, OSError) as e:  # as any session file: stop, keep the rest
                delivery = dataclasses.replace(delivery, stopped=f"recording: {e}")
        self.app.call_from_thread(self._delivered, delivery)

    def _delivered(self, d: Delivery) -> None:
        r = self.runner
        if r is None or r.stage != Stage.DELIVERING:
            return
        details = {
            "source": self.source.name if self.source else "n/a",
            "pads_delivered": pad_list(d.pads),
            "pads_missing": str(len(d.missing)),
        }
        if self._abort_after_delivery:  # Escape during the stimulus: its row, then the end
            self._apply(
                r.delivery_stopped(
                    "session aborted", d.onset, d.offset, details, acknowledged=d.pads
                )
            )
            self._apply(r.abort())
            return
        if d.stopped:
            way_out = "a: rearm, then Space presents it again" if self.stopped else "Space: again"
            presented = self._presented
            self.say(
                f"[red]stimulus stopped: {escape(d.stopped)}[/red]. {way_out}",
                lambda: self._presented == presented,
            )
            self._apply(
                r.delivery_stopped(d.stopped, d.onset, d.offset, details, acknowledged=d.pads)
            )
            return
        trial = r.current.trial if r.current else 0
        self._apply(
            r.delivered(
                d.onset,
                d.offset,
                details,
                planned=d.planned,
                acknowledged=d.pads,
                known=d.acknowledged_known,
            )
        )
        row = r.last_row
        if r.stage != Stage.RESPONDING and row is not None and row.invalid_reason:
            self.say(
                f"[red]trial {trial}: {escape(row.invalid_reason)}[/red]; presented again at the "
                "end of the phase (check the stimulator link)"
            )
            self._refresh()

    def on_key(self, event: Key) -> None:
        r = self.runner
        if r is None or event.key in CONTROL_KEYS or event.character is None:
            return
        if r.protocol.class_for_key(event.character) is None:
            return
        event.stop()
        if r.stage == Stage.DELIVERING:
            self.say("wait for the stimulus to end", lambda: r.stage == Stage.DELIVERING)
        self._apply(r.respond_key(event.character, self.clock.now()))

    def action_next(self) -> None:
        r = self.runner
        if r is not None:
            self._apply(
                r.begin() if r.stage in (Stage.INTRODUCTION, Stage.PHASE_DONE) else r.next()
            )

    def action_undo(self) -> None:
        if self.runner is not None:
            self._apply(self.runner.undo())

    def action_invalid(self) -> None:
        r = self.runner
        if r is not None:
            if r.stage == Stage.DELIVERING:
                self._cancel.set()
            self._apply(r.mark_invalid())

    def action_pause(self) -> None:
        r = self.runner
        if r is None:
            return
        if r.stage == Stage.PAUSED:
            if self.stopped:
                self.action_rearm()
                return
            self.say("")
            self._apply(r.unpause())
        else:
            self._cancel.set()
            self._apply(r.pause())

    def action_rearm(self) -> None:
        """After a stop (F12, watchdog, lost link): the experimenter allows stimulation again."""
        r = self.runner
        if self.stim is None or not self.stopped:
            return
        try:
            self.stim.rearm()
        except PsychotactError as e:
            self.say(f"[red]{escape(str(e))}[/red]", lambda: self.stopped)
            self._refresh()
            return
        if r is not None and r.stage == Stage.PAUSED:
            self._apply(r.unpause())
        self.say("rearmed: Space presents the stimulus")
        self._refresh()

    def action_leave(self) -> None:
        r = self.runner
        untouched = (
            r is not None
            and not r.rows
            and r.stage in (Stage.INTRODUCTION, Stage.READY)
            and self._presented == 0
            and not (self.prepared and self.prepared.resumed)
        )
        if r is None or r.done or untouched:  # nothing presented yet: nothing to abort
            self.papp.pop_screen()
            return
        if not self._abort_armed:
            self._abort_armed = True
            self.say(
                "[yellow]Escape again aborts the session (Resume on the set-up screen "
                "continues it later)[/yellow]",
                lambda: self._abort_armed,
            )
            self._refresh()
            return
        self._cancel.set()
        if r.stage == Stage.DELIVERING and self.deliverer is not None:
            self._abort_after_delivery = True  # the stimulus's row first, once it has stopped
            self.say("aborting: stopping the stimulus", lambda: r.stage == Stage.DELIVERING)
            self._refresh()
            return
        self._apply(r.abort())

    def _emergency(self) -> None:
        self._cancel.set()
        if self.stim is not None:
            self.stim.emergency_stop(reason="F12 on the session screen")
        r = self.runner
        if self.prepared is not None:
            self.prepared.recorder.note("emergency_stop", reason="F12")
        if r is not None and not r.done and r.stage != Stage.PAUSED:
            self._apply(r.pause())
        self.say("[b red]STOPPED (F12)[/b red]: a rearms and continues", lambda: self.stopped)

    # --- familiarization view -----------------------------------------------------------------
    def _live_contacts(self) -> list[bool]:
        contacts = self.source.contacts() if self.source is not None else None
        if contacts is not None:  # a source that senses them itself (live)
            return contacts
        plan = self._plan
        on = plan.sensors_at(self.clock.now() - self._plan_onset) if plan else frozenset()
        return [s + 1 in on for s in range(64)]

    def _live_pads(self) -> frozenset[int]:
        return frozenset(self.stim.state.active) if self.stim is not None else frozenset()

    def _seen(self) -> Live:  # polled for the subject's screen, which decides what to show
        on = frozenset(i + 1 for i, c in enumerate(self._live_contacts()) if c)
        return Live(self._live_pads(), on, self.stim is not None and self.stim.state.stopped)

    # --- rendering -----------------------------------------------------------------------------
    def _beat(self) -> None:
        if self.devices is not None and self.devices.owned and self.stim is not None:
            self.stim.heartbeat()
        self._refresh()

    def _refresh(self) -> None:
        q = self.query_one
        if self.prepared is None and not self.error and self.query("#setup"):
            return
        if self.error or self.prepared is None:
            q("#task", Static).update(f"[red]{escape(self.error or 'starting ...')}[/red]")
            q("#familiarization-view").display = False
            return
        p, r = self.prepared, self.prepared.runner
        if self.stopped != self._shown_stopped:  # the footer's rearm key comes and goes
            self._shown_stopped = self.stopped
            self.refresh_bindings()
        v = trial_view(r)
        message = self._current_message()
        if self.stopped and not message:
            self._say_stopped()
            message = self.message
        elif self.deliverer is None and r.stage == Stage.READY and not message:
            message = f"[yellow]{escape(self._connection_text())}[/yellow]"
        where = f"phase {r.phase.value}" if r.phase and not r.done else r.stage.value
        q("#task", Static).update(
            escape(
                f"{p.protocol.task.value} · {p.protocol.name} · sub-{p.request.subject} "
                f"{p.paths.label} · {where}"
            )
        )
        q("#trial", Static).update(v.trial)
        q("#progress").display = not r.done
        q("#progress", ProgressBar).update(total=v.progress[1], progress=v.progress[0])
        q("#apply", Static).update(v.apply)
        q("#instruction", Static).update(v.instruction)
        shown = "Stopped." if self.stopped and r.stage == Stage.PAUSED else v.prompt
        q("#prompt", Static).update(f"{shown}\n{message}" if message else shown)
        q("#feedback", Static).update(v.feedback)
        q("#keys", Static).update(keys_line(p.protocol))
        summary = session_summary(r) if r.done else v.summary
        q("#summary", Static).update(escape(summary))
        q("#summary").display = bool(summary)
        q("#familiarization-view").display = v.familiarization
        q("#status", Static).update(self._status_line())

    def _status_line(self) -> str:
        elapsed = int(time.monotonic() - self._started)
        stim = self._connection_text()
        if self.stim is not None:
            st = self.stim.state
            stim = f"stimulator {st.link} ({st.url})" + (" STOPPED, a: rearm" if st.stopped else "")
            stim += f", {len(st.active)} pads on" if st.active else ""
        p = self.prepared
        eskin = f"e-skin: {p.source}" if p else ""
        status = self.source.status() if self.source is not None else None
        if status is not None:
            eskin = status
        view = f"   {self.feed.status()}" if self.feed else ""
        line = f"elapsed {elapsed // 3600:d}:{elapsed // 60 % 60:02d}:{elapsed % 60:02d}   {stim}   {eskin}{view}"
        return escape(line)


Number = TypeVar("Number", int, float)


def _number(kind: type[Number], text: str, what: str) -> Number | None:
    if not text:
        return None
    try:
        return kind(text)
    except ValueError:
        a = "a number" if kind is float else "a whole number"
        raise InputError(f"{what}: give {a}, not {text!r}") from None
