"""Errors that reach the user as one line and an exit code, never a traceback."""

from __future__ import annotations

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DEVICE = 3
EXIT_INTERRUPTED = 130


class PsychotactError(Exception):
    exit_code = 1


class InputError(PsychotactError):
    """Bad input: a malformed file, a wrong flag, a refused value."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, message: str, *, where: str | None = None) -> None:
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}" if where else message)


class DeviceError(PsychotactError):
    """A device problem: cannot open a port, no reply, a garbled reply."""

    exit_code = EXIT_DEVICE
