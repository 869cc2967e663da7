"""The app as every screen sees it: settings, subjects, selection, the shared stimulator, F12.

Screens are typed against :class:`BaseApp`, never the full app (``tui.app``), which
knows the screens: so no screen module imports the module that imports it.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import os
import signal
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING, Generic, TypeVar

from textual.app import App
from textual.screen import Screen

from psychotact.config import UI_HEARTBEAT_S, Settings
from psychotact.files.subjects import SubjectStore
from psychotact.model.protocol import TaskId
from psychotact.signals import STOP_SIGNALS, exit_code, signal_name
from psychotact.tui.widgets.footer import STOP_BINDING

if TYPE_CHECKING:
    from types import FrameType
    from typing import Any

    from psychotact.stim.driver import Stimulator

    # what signal.getsignal returns and signal.signal takes
    SignalHandler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None

EMERGENCY_KEY = STOP_BINDING.key
HEADER_CLASSES = ("-stim-simulated", "-stim-real", "-stim-stimulating", "-stim-down")
HEARTBEAT_S = UI_HEARTBEAT_S  # the UI tells the stimulator watchdog it is alive this often
HEADER_REFRESH_S = 0.5
# After a stop signal the app has this long to wind down before the process ends anyway
# (a closed terminal can leave Textual's shutdown waiting on a tty that is gone).
SIGNAL_EXIT_GRACE_S = 10.0


class BaseApp(App[None]):
    TITLE = "psychotact"
    # F12, priority: works on every screen, inside modals and while an Input has focus;
    # the footer (StopFooter) shows it at its right edge, so it is never cut off.
    BINDINGS = [STOP_BINDING]

    def __init__(self, settings: Settings) -> None:
        super().__init__()
        self.settings = settings
        self.store = SubjectStore(settings.data_dir)
        self.selected_subject: str | None = None
        self.selected_task: TaskId | None = None
        from psychotact.stim.shared import SharedStimulator

        # The app's stimulator: connected in a worker, shared by every screen (each one
        # that drives pads borrows it through a lease, psychotact.stim.lease).
        self.stimulators = SharedStimulator(settings, traffic_dir=settings.data_dir / "logs")
        # Called, in order, by the emergency stop; every one runs even if one fails.
        self.stop_handlers: list[Callable[[], None]] = [self._stop_app_stimulator]
        # Why the stop handlers run (F12, a signal, the app's exit): what a screen's handler
        # records, so a closed terminal is never journalled as a key press.
        self.stop_reason = "F12"
        # Set by run_app (the process's own app, never a test's): after a stop signal the
        # process ends within SIGNAL_EXIT_GRACE_S even if the shutdown hangs.
        self.process_exit_on_hang = False
        self.run_returned = threading.Event()
        # Lab Streaming Layer in the header: "LSL" while a session's outlets stream
        # ("LSL: ..." when they failed); None: off.
        self.lsl_status: str | None = None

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

    def _stop_app_stimulator(self) -> None:
        self.stimulators.stop("emergency stop (F12)")

    def _stop_all(self, reason: str) -> None:
        """The app's stimulator, then every other stop handler, whatever fails."""
        self.stop_reason = reason
        with contextlib.suppress(Exception):
            self.stimulators.stop(reason)
        for handler in list(self.stop_handlers):
            if handler != self._stop_app_stimulator:
                with contextlib.suppress(Exception):  # stopping the others matters more
                    handler()

    @property
    def stimulator_condition(self) -> str:
        return self.stimulators.condition()

    @property
    def stimulator_header(self) -> str:
        """The stimulator's part of the header: "STOPPED" without the reason, which is long."""
        return self.stimulators.label(stop_reason=False)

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
        wanted = f"-stim-{self.stimulator_condition}"
        if not self.has_class(wanted):
            self.remove_class(*HEADER_CLASSES)
            self.add_class(wanted)

    def _on_stop_signal(self, signum: int) -> None:
        # Ctrl+C, SIGTERM, SIGHUP (terminal closed, SSH dropped), SIGQUIT: stim off first.
        self._stop_all(f"signal {signal_name(signum)}")
        self.exit(return_code=exit_code(signum))
        if self.process_exit_on_hang:
            threading.Thread(
                target=self._end_if_still_running,
                args=(exit_code(signum),),
                name="exit after a stop signal",
                daemon=True,
            ).start()

    def _end_if_still_running(self, code: int) -> None:
        if self.run_returned.wait(SIGNAL_EXIT_GRACE_S):
            return
        # Still here: the shutdown hangs. Stimulation is off already; make sure, then go
        # (a lease still being given back is stopped again, not waited for).
        with contextlib.suppress(Exception):
            self.stop_everything("stop signal: the app did not wind down", wait_releases=False)
        os._exit(code)

    def _install_signal_handlers(self) -> None:
        loop = asyncio.get_running_loop()
        self._signals_installed: list[int] = []
        self._signals_previous: dict[int, SignalHandler] = {}
        for sig in STOP_SIGNALS:
            try:
                previous = signal.getsignal(sig)
                loop.add_signal_handler(sig, self._on_stop_signal, sig)
            except (NotImplementedError, RuntimeError, ValueError):
                continue  # not the main thread, or no signals on this platform
            self._signals_installed.append(sig)
            self._signals_previous[sig] = previous

    def _remove_signal_handlers(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in getattr(self, "_signals_installed", []):
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)
                # asyncio leaves the default action: put back the caller's (cli.main's)
                previous = self._signals_previous.get(sig)
                if previous is not None:
                    signal.signal(sig, previous)
        self._signals_installed = []

    def on_unmount(self) -> None:
        """Normal exit, crash or signal: nothing stimulates after the app.

        After an unhandled exception Textual exits the app, and so unmounts it: this runs
        then too (``run_app`` stops once more in case the app never got this far).
        """
        self.stop_everything("app exit")
        self._remove_signal_handlers()
        gc.unfreeze()

    def stop_everything(self, reason: str, wait_releases: bool = True) -> None:
        """Every stimulation off and the stimulator closed; safe to call more than once.

        A lease that a screen which left is still giving back (on the releases' thread) is
        stopped with the rest, then waited for (``wait_releases``; a bounded wait): the app
        does not end half-way through it."""
        self._stop_all(reason)
        with contextlib.suppress(Exception):
            if wait_releases:
                self.stimulators.close()
            else:
                self.stimulators.close(release_wait_s=0.0)

    def on_mount(self) -> None:
        self._install_signal_handlers()
        if self.stimulators.url.startswith("sim://"):
            # In-process and fast: connected before the first frame, so the header is stable.
            self.stimulators.connect()
        else:
            self.connect_stimulator()
        self._refresh_header()
        self.heartbeat_timer = self.set_interval(
            HEARTBEAT_S, self.stimulators.heartbeat, name="stimulator heartbeat"
        )
        self.set_interval(HEADER_REFRESH_S, self._refresh_header, name="stimulator header")
        self.show_first_screens()
        # What it took to start the app (modules, Textual, numpy) lives as long as the app:
        # out of every full collection, which otherwise scans it all and held the UI thread
        # 40-80 ms now and then while the hand streamed (bench ui). Garbage first, so none
        # is kept; given back at unmount (a test process starts many apps).
        gc.collect()
        gc.freeze()

    def show_first_screens(self) -> None:
        """What the app shows once the stimulator is on its way (the full app: its home)."""

    def action_emergency_stop(self) -> None:
        self.stop_reason = "F12"
        failures = []
        for handler in list(self.stop_handlers):
            try:
                handler()
            except Exception as e:  # a failing handler must not keep the others from running
                failures.append(str(e))
        if failures:
            self.notify("STOP sent, but: " + "; ".join(failures), severity="error", timeout=10)
        else:
            self.notify("Stimulation stopped", severity="warning", timeout=4)


ResultType = TypeVar("ResultType")


class AppScreen(Screen[ResultType], Generic[ResultType]):
    """A screen of the psychotact app, which it is given when made.

    ``papp`` is the app, typed: there before the screen is attached (some screens read
    the settings in ``__init__``), and with no ``getattr`` or cast at the use.
    """

    def __init__(self, app: BaseApp) -> None:
        super().__init__()
        self.papp = app
