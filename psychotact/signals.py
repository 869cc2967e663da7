"""Stop signals: Ctrl+C, SIGTERM, SIGHUP and SIGQUIT all unwind the same way.

SIGHUP is what a process gets when its terminal closes or an SSH connection
drops; SIGQUIT is Ctrl+\\. By default both kill Python at once, skipping every
``finally`` and ``with`` block, so a stimulator that was on stays on. While
``stop_on_signals()`` is active, each of the four raises ``Interrupted`` in the
main thread instead: every ``with`` block around a stimulator unwinds and sends
``stim off``, and the command exits with ``exit_code(signum)``.

Exit codes: 130 for Ctrl+C (SIGINT, as before); 128 + the signal's number for
the others (SIGHUP 129, SIGQUIT 131, SIGTERM 143), what a shell reports for a
process ended by that signal, but only after stimulation was stopped.

Only the first signal raises. Another one while unwinding is ignored, so a
second Ctrl+C (or the SIGHUP that follows a closed terminal) cannot cut the
stop sequence short; SIGKILL still ends the process. The app (Textual) installs
its own handlers on its event loop for the same signals (``tui/app.py``).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

from psychotact.errors import EXIT_INTERRUPTED

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
    if hasattr(signal, name)  # Windows has neither SIGHUP nor SIGQUIT
)


def exit_code(signum: int) -> int:
    """130 for Ctrl+C, 128 + signum for the other stop signals."""
    return EXIT_INTERRUPTED if signum == signal.SIGINT else 128 + signum


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived. A KeyboardInterrupt, so code that already unwinds on
    Ctrl+C unwinds on every stop signal, and ``except Exception`` never swallows it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal_name(signum))
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return exit_code(self.signum)


def interrupted_exit_code(error: BaseException) -> int:
    """The exit code for an interrupt: the signal's, 130 for a plain KeyboardInterrupt."""
    return error.exit_code if isinstance(error, Interrupted) else EXIT_INTERRUPTED


def interrupted_message(error: BaseException) -> str:
    if isinstance(error, Interrupted) and error.signum != signal.SIGINT:
        return f"interrupted ({signal_name(error.signum)})"
    return "interrupted"


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Stop signals raise ``Interrupted`` inside the block; the previous handlers come back after.

    Off the main thread (where Python cannot install handlers) it does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        if raised.is_set():
            return  # already unwinding: let the stop sequence finish
        raised.set()
        raise Interrupted(signum)

    previous: dict[int, Any] = {}
    for sig in STOP_SIGNALS:
        with contextlib.suppress(OSError, ValueError):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for signum, old in previous.items():
            with contextlib.suppress(OSError, ValueError, TypeError):
                signal.signal(signum, old if old is not None else signal.SIG_DFL)
