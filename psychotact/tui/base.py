"""The app as every screen sees it: settings, subjects, selection, the shared stimulator, F12.

Screens are typed against :class:`BaseApp`, never the full app (``tui.app``), which
knows the screens: so no screen module imports the module that imports it.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import time
import weakref
from collections.abc import Callable
from typing import TYPE_CHECKING, Generic, TypeVar

from rich.console import RenderableType
from textual import events, on
from textual.app import App
from textual.binding import Binding
from textual.message import Message
from textual.reactive import Reactive
from textual.screen import Screen
from textual.widgets import Header

from psychotact.config import UI_HEARTBEAT_S, Settings
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import TaskId
from psychotact.signals import exit_code
from psychotact.stim.driver import open_stimulators
from psychotact.tui.collector import CHECK_S, Freezer
from psychotact.tui.guard import DRAIN_S, StopGuard
from psychotact.tui.widgets.footer import KEYS_BINDING, REARM_WAY, STOP_BINDING

if TYPE_CHECKING:
    from textual.driver import Driver

    from psychotact.stim.driver import Stimulator

HEADER_CLASSES = (
    "-stim-simulated",
    "-stim-real",
    "-stim-stimulating",
    "-stim-down",
    "-stim-unused",
)
HEARTBEAT_S = UI_HEARTBEAT_S  # the UI tells the stimulator watchdog it is alive this often
HEADER_REFRESH_S = 0.5
# at most this long, for what the app still gives back before a screen takes a subject's
# lock (a session, a calibration, the mapping editor); a lock still held then is refused
RELEASES_WAIT_S = 30.0
# Keys Textual draws as symbols, in words (get_key_display); short: the session's footer
# holds every key at 100 columns.
KEY_WORDS = {"backspace": "bksp"}


class Heartbeat(Message):
    """Posted by the app to itself every HEARTBEAT_S; its handler feeds the watchdogs.

    Handled by the app's own message pump, the one the emergency key's event goes
    through: each feed says that pump has taken every message posted before this one.
    """


class StopRequested(Message):
    """From the stop guard (a stop signal, the terminal gone): stop, then exit with ``code``."""

    def __init__(self, reason: str, code: int) -> None:
        super().__init__()
        self.reason = reason
        self.code = code


def _driver_class() -> type[Driver] | None:
    if sys.platform == "win32":  # pragma: no cover - Textual's own driver there
        return None
    from psychotact.tui.terminal import AppDriver

    return AppDriver


class BaseApp(App[None]):
    TITLE = "psychotact"
    # F12, priority: works on every screen, inside modals and while an Input has focus;
    # the footer (StopFooter) shows it at its right edge, so it is never cut off.
    BINDINGS = [STOP_BINDING, KEYS_BINDING]
    # The header's subtitle: the stimulator's line, which changes twice a stimulus. Textual's
    # App.sub_title repaints the whole screen at each change (one full render of it: half of
    # a session screen's full renders, bench ui); the headers watch it and draw only it.
    sub_title: Reactive[str] = Reactive("", compute=False, repaint=False)

    def __init__(self, settings: Settings, *, no_stimulator: str | None = None) -> None:
        """``no_stimulator``: why this app opens no stimulator (``map edit``), or None."""
        # Output that never holds the UI loop, and a terminal that goes ends the app.
        super().__init__(driver_class=_driver_class())
        self.settings = settings
        self.store = SubjectStore(settings.data_dir)
        self.selected_subject: str | None = None
        self.selected_task: TaskId | None = None
        from psychotact.stim.shared import SharedStimulator

        # The app's stimulator: connected in a worker, shared by every screen (each one
        # that drives pads claims it: its caps and anodes on top, psychotact.stim.claims).
        self.stimulators = SharedStimulator(settings, traffic_dir=settings.data_dir / "logs")
        self.stimulators.unused = no_stimulator  # the port stays free for an app that drives pads
        # The stop path (stop): first the rearms under way are told (ScreenStimulator.attach;
        # thread-safe), then every driver stops, then the screens' own handlers, in order.
        self.rearm_watchers: list[Callable[[], None]] = []
        self.stop_handlers: list[Callable[[], None]] = []
        # Why the stop handlers run (F12, a signal, the app's exit): what a screen's handler
        # records, so a closed terminal is never journalled as a key press.
        self.stop_reason = "F12"
        # The app's exit has run the stop already (exit, on_stop_requested): once is enough.
        self._stopped_for_exit = False
        # Set by run_app (the process's own app, never a test's): after a stop signal the
        # process ends within the guard's grace even if the app does not wind down.
        self.process_exit_on_hang = False
        # Stop signals and a terminal that goes, heard off the UI loop (psychotact.tui.guard).
        self.guard = StopGuard(self._stop_now, self._ask_stop, drain=self._drain_stops)
        # Lab Streaming Layer in the header: "LSL" while a session's outlets stream
        # ("LSL: ..." when they failed); None: off.
        self.lsl_status: str | None = None
        # What lives as long as the process, out of the full collections (tui.collector).
        self.freezer = Freezer()
        # The header colour each screen was last given (_refresh_header); weak: a screen
        # that is gone is not kept for it.
        self._header_colours: weakref.WeakKeyDictionary[Screen, str] = weakref.WeakKeyDictionary()

    # -- the stimulator ---------------------------------------------------------------
    @property
    def stimulator(self) -> Stimulator | None:
        """The connected driver (thread-safe), or None while connecting or after a failure."""
        return self.stimulators.driver

    def connect_stimulator(self, url: str | None = None) -> None:
        """(Re)connect in a thread worker; the header follows."""
        self.run_worker(
            lambda: self.stimulators.connect(url),
            thread=True,
            exit_on_error=False,
            group="stimulator",
            exclusive=True,
            name="connect stimulator",
        )

    @property
    def stimulator_label(self) -> str:
        return self.stimulators.label()

    def stop(self, reason: str, drain_s: float = 0.0) -> list[str]:
        """The one stop path: F12, a stop signal, the terminal gone, the app's exit.

        In this order, each step whatever failed before it: (1) every rearm under way is
        told (it does not unlatch after this stop); (2) ``stim off`` on every driver of the
        process: the app's, the ones being given back, any a screen opened itself; (3) the
        screens' ``stop_handlers``: each its own driver, then what it records (the
        interrupted trial's row, the journal). On the UI thread; for a stop signal the
        guard has run steps 1 and 2 from its own thread already, and waited (at most
        ``guard.DRAIN_S``) for the stop's replies; the app's exit waits ``drain_s`` here.
        Returns what failed."""
        self.stop_reason = reason
        failures = self._stop_now(f"emergency stop ({reason})")
        if drain_s > 0:
            self._drain_stops(drain_s)
        for handler in list(self.stop_handlers):
            try:
                handler()
            except Exception as e:  # a failing handler must not keep the others from running
                failures.append(str(e))
        return failures

    def _stop_now(self, reason: str) -> list[str]:
        """Steps 1 and 2 of :meth:`stop`: thread-safe, the guard's as well."""
        failures = []
        for told in list(self.rearm_watchers):
            try:
                told()
            except Exception as e:
                failures.append(str(e))
        try:
            self.stimulators.stop(reason)
        except Exception as e:
            failures.append(str(e))
        for driver in open_stimulators():
            try:
                driver.emergency_stop(reason)
            except Exception as e:
                failures.append(str(e))
        return failures

    def _drain_stops(self, real_s: float) -> None:
        """Wait, at most ``real_s`` in all, until every driver's stop has been answered."""
        deadline = time.monotonic() + real_s
        for driver in open_stimulators():
            left = deadline - time.monotonic()
            if left <= 0:
                return
            with contextlib.suppress(Exception):
                driver.wait_stopped(left)

    def _ask_stop(self, reason: str, code: int) -> None:
        self.post_message(StopRequested(reason, code))  # thread-safe

    def on_stop_requested(self, message: StopRequested) -> None:
        self.stop(message.reason)
        self._stopped_for_exit = True
        self.exit(return_code=message.code)

    def exit(
        self, result: None = None, return_code: int = 0, message: RenderableType | None = None
    ) -> None:
        """The app ends (ctrl+q, a screen's own exit, a stop signal's): its stop comes first,
        while every screen still hears it. Textual closes the screens before the app's own
        unmount, so a stop from there reached no screen: a trial under way had no row. The
        stop's replies are waited for first (at most ``guard.DRAIN_S``, on the UI thread: the
        app is ending), so that row says what the box acknowledged."""
        if not self._stopped_for_exit:
            self._stopped_for_exit = True
            self.stop("app exit", drain_s=DRAIN_S)
        super().exit(result, return_code, message)

    def terminal_gone(self, why: str) -> None:
        """The terminal went away (the writer's thread): as after SIGHUP."""
        self.guard.request(why, exit_code(signal.SIGHUP))

    @property
    def stimulator_condition(self) -> str:
        return self.stimulators.condition()

    @property
    def stimulator_header(self) -> str:
        """The stimulator's part of the header: what it does first, "STOPPED" without the
        reason, which is long."""
        return self.stimulators.headline()

    @property
    def header_label(self) -> str:
        """The header's subtitle: the stimulator, and LSL when it is on."""
        label = self.stimulator_header
        return f"{label} · {self.lsl_status}" if self.lsl_status else label

    def _refresh_header(self) -> None:
        label = self.header_label
        if self.sub_title != label:
            self.sub_title = label
        # The header's colour says at a glance: simulated, a real box, stimulating, down.
        # On the headers themselves: a class on the app restyled every widget of the
        # screen, twice a stimulus (a fifth of the UI thread's time in a session).
        # On the shown screen's only, and only when it changed: a query of every screen's
        # widgets each 0.5 s was 8 % of the UI thread in a session (bench ui); a screen
        # shown again gets its colour then (AppScreen._header_colour).
        wanted = f"-stim-{self.stimulator_condition}"
        if not self.screen_stack:  # the app is closing: its screens are gone
            return
        screen = self.screen
        if self._header_colours.get(screen) == wanted:
            return
        headers = screen.query(Header)
        for header in headers:  # restyled once (each class change restyles it whole)
            header.remove_class(*HEADER_CLASSES, update=False)
            header.add_class(wanted)
        if headers:  # not composed yet: asked again at the next tick
            self._header_colours[screen] = wanted

    def on_unmount(self) -> None:
        """Normal exit, crash or signal: nothing stimulates after the app.

        After an unhandled exception Textual exits the app, and so unmounts it: this runs
        then too (``run_app`` stops once more in case the app never got this far).
        """
        self.stop_everything("app exit")
        if not self.process_exit_on_hang:  # the process's own app: run_app, after Textual's end
            self.guard.close()
        self.freezer.close()

    def stop_everything(self, reason: str, wait_releases: bool = True) -> None:
        """Every stimulation off and the stimulator closed; safe to call more than once.

        What a screen which left is still giving back (on the releases' thread: its
        devices, files, the subject's lock) is stopped with the rest, then waited for (``wait_releases``; a bounded wait): the app
        does not end half-way through it."""
        self.stop(reason)
        with contextlib.suppress(Exception):
            if wait_releases:
                self.stimulators.close()
            else:
                self.stimulators.close(release_wait_s=0.0)

    def when_released(self, screen: Screen, then: Callable[[], None]) -> None:
        """``then`` on the UI thread once what the app is giving back has been given (at
        most ``RELEASES_WAIT_S``): at once when nothing is. The screen before, of the same
        subject, gives back the subject's lock on the releases' thread: a calibration or
        mapping editor opened right after a session was refused "in use by this process".
        Not on the UI thread: a thread of ``screen``'s waits; nothing runs if it left."""
        releases = self.stimulators.releases
        if not releases.pending:
            then()
            return

        def on_the_loop() -> None:
            if screen.is_attached:
                then()

        def wait() -> None:
            releases.wait(RELEASES_WAIT_S)
            self.call_from_thread(on_the_loop)

        screen.run_worker(wait, name="released", thread=True, exit_on_error=False)

    def on_mount(self) -> None:
        # On the main thread (the process's app, a test's): stop signals go to the guard.
        self.guard.end_process = self.process_exit_on_hang
        self.guard.start()
        if self.stimulators.unused is not None:
            self.stimulators.connect()  # opens nothing: the header says why
        elif self.stimulators.url.startswith("sim://"):
            # In-process and fast: connected before the first frame, so the header is stable.
            self.stimulators.connect()
        else:
            self.connect_stimulator()
        self._refresh_header()
        self.heartbeat_timer = self.set_interval(
            HEARTBEAT_S, lambda: self.post_message(Heartbeat()), name="stimulator heartbeat"
        )
        self.set_interval(HEADER_REFRESH_S, self._refresh_header, name="stimulator header")
        self.show_first_screens()
        # What it took to start the app (modules, Textual, numpy) lives as long as the app,
        # and so does what a screen imports later (scipy.signal at a session's start): out
        # of every full collection, which otherwise scans it all (50-70 ms of the UI thread
        # each, bench ui); given back at unmount (a test process starts many apps).
        self.freezer.start()
        self.set_interval(CHECK_S, self.freezer.check, name="freeze what was imported")

    def show_first_screens(self) -> None:
        """What the app shows once the stimulator is on its way (the full app: its home)."""

    def on_heartbeat(self, _: Heartbeat) -> None:
        for driver in open_stimulators():  # the app's, and any a screen opened itself
            driver.heartbeat()

    def get_key_display(self, binding: Binding) -> str:
        """A key as the footers and key lists show it: its name where Textual draws a
        symbol (⏎, ⌫, the arrows). Terminals disagree on those symbols' width (tmux draws
        ⏎ and ⌫ two columns wide, Rich counts one), so a footer that held one was drawn
        two columns too wide and lost the end of its last key, "f12 STOP stim"."""
        shown = super().get_key_display(binding)
        if shown.isascii():
            return shown
        modifiers, key = binding.parse_key()
        key = KEY_WORDS.get(key, key)
        if "ctrl" in modifiers:
            modifiers.remove("ctrl")
            key = f"^{key}"
        return "+".join([*modifiers, key])

    def action_toggle_keys(self) -> None:
        """F1: every key of the screen in a panel at the side (the footer may leave some
        out on a small terminal, and says so), or the panel away again."""
        if self.screen.query("HelpPanel"):
            self.action_hide_help_panel()
        else:
            self.action_show_help_panel()

    def action_emergency_stop(self) -> None:
        failures = self.stop("F12")
        if failures:
            self.notify("STOP sent, but: " + "; ".join(failures), severity="error", timeout=10)
        elif self.stimulators.unused is not None:
            # map edit's app: no screen here stimulates, so none to rearm on (the toast
            # spoke of one)
            self.notify(
                f"Stimulation stopped: this app opens no stimulator ({self.stimulators.unused})",
                severity="warning",
                timeout=4,
            )
        else:
            # the way out, here too: the screens that stimulate say it again
            self.notify(
                f"Stimulation stopped: {REARM_WAY} on a screen that stimulates",
                severity="warning",
                timeout=4,
            )


ResultType = TypeVar("ResultType")


class AppScreen(Screen[ResultType], Generic[ResultType]):
    """A screen of the psychotact app, which it is given when made.

    ``papp`` is the app, typed: there before the screen is attached (some screens read
    the settings in ``__init__``), and with no ``getattr`` or cast at the use.
    """

    def __init__(self, app: BaseApp) -> None:
        super().__init__()
        self.papp = app

    @on(events.ScreenResume)
    def _header_colour(self, _: events.ScreenResume) -> None:  # whatever a subclass defines
        self.papp._refresh_header()  # this screen's header in the stimulator's colour, at once
