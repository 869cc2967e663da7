"""The debug log: what caused a failure, whole, while the user sees one line.

Records go to ``<data folder>/logs/psychotact.log`` (rotated at 1 MB, three old files
kept) and, with the global ``--debug``, to the terminal as well, tracebacks and their
causes included. The file is opened only when something is recorded: a run that
records nothing (a bad input is recorded only with ``--debug``) leaves the data folder
as it was, and a data folder that cannot be written loses the record, never the run.
"""

from __future__ import annotations

import contextlib
import logging
import logging.handlers
import sys
from pathlib import Path
from typing import Any, TextIO

LOGGER = "psychotact"
MAX_BYTES = 1_000_000
BACKUPS = 3
FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def log_path(data_dir: Path) -> Path:
    return data_dir / "logs" / "psychotact.log"


class _LazyFile(logging.handlers.RotatingFileHandler):
    """Makes the logs folder and opens the file on the first record."""

    def __init__(self, path: Path) -> None:
        super().__init__(
            path, maxBytes=MAX_BYTES, backupCount=BACKUPS, encoding="utf-8", delay=True
        )

    def _open(self) -> Any:
        Path(self.baseFilename).parent.mkdir(parents=True, exist_ok=True)
        return super()._open()

    def handleError(self, record: logging.LogRecord) -> None:
        pass  # a read-only or full data folder: the record is lost, the run goes on quietly

    def close(self) -> None:
        # Closing flushes what the stream still holds; a full disk refuses it there, not in
        # emit (no handleError): those records are lost, the run's end is not.
        with contextlib.suppress(OSError):
            super().close()


class _Terminal(logging.StreamHandler[TextIO]):
    """Standard error as it is at each record (the app redirects it while it runs)."""

    def emit(self, record: logging.LogRecord) -> None:
        self.stream = sys.stderr
        super().emit(record)

    def handleError(self, record: logging.LogRecord) -> None:
        pass  # the terminal went away (SIGHUP)


def stop() -> logging.Logger:
    """No more records to the file or the terminal (the end of a run)."""
    logger = logging.getLogger(LOGGER)
    for old in [h for h in logger.handlers if isinstance(h, (_LazyFile, _Terminal))]:
        logger.removeHandler(old)
        old.close()
    return logger


def setup(data_dir: Path | None, debug: bool = False) -> logging.Logger:
    """The ``psychotact`` logger, writing to ``data_dir``'s log (if given) and, if ``debug``,
    to the terminal. Called again (each ``cli.main``), it replaces what it set up before."""
    logger = stop()
    logger.setLevel(logging.DEBUG)
    logger.propagate = False
    formatter = logging.Formatter(FORMAT)
    handlers: list[logging.Handler] = []
    if data_dir is not None:
        file = _LazyFile(log_path(data_dir))
        file.setLevel(logging.DEBUG if debug else logging.INFO)
        handlers.append(file)
    if debug:
        handlers.append(_Terminal())
    for handler in handlers:
        handler.setFormatter(formatter)
        logger.addHandler(handler)
    return logger
