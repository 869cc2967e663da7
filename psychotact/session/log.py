"""The crash-safe trial log: a TSV appended, flushed and fsynced row by row.

A power cut can leave at most a partial last line; reading the log drops it
(the trial has no row, so it is presented again). Undo removes the last row
by truncating the file back to where that row began, then fsyncs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from psychotact.errors import InputError
from psychotact.files.atomic import fsync_dir
from psychotact.files.durable import AppendFile, LogWriteError
from psychotact.session.rows import COLUMNS, LATER_COLUMNS, TrialRow

HEADER = "\t".join(COLUMNS) + "\n"
EARLIER_COLUMNS = tuple(c for c in COLUMNS if c not in LATER_COLUMNS)  # an older app's log


def read_rows(path: Path) -> tuple[list[TrialRow], int]:
    """The complete rows of a log and the byte length they occupy (partial tail excluded)."""
    raw = Path(path).read_bytes()
    if not raw:
        return [], 0
    end = raw.rfind(b"\n") + 1  # bytes after the last newline are a torn write
    try:
        text = raw[:end].decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"not UTF-8 text (byte {e.start})", where=str(path)) from None
    lines = text.splitlines()
    if not lines:
        return [], 0
    header = lines[0].split("\t")
    if tuple(header) not in (COLUMNS, EARLIER_COLUMNS):
        raise InputError("the header is not a psychotact trial log", where=f"{path}:1")
    rows = []
    for n, line in enumerate(lines[1:], start=2):
        cells = dict(zip(header, line.split("\t"), strict=False))
        rows.append(TrialRow.from_cells(cells, where=f"{path}:{n}"))
    return rows, end


class TrialLog:
    """An open trial log; every ``append`` is on disk when it returns (``O_APPEND``)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        existed = self.path.exists()
        self.rows: list[TrialRow] = []
        self.dropped_partial = False
        end = 0
        if existed:
            self.rows, end = read_rows(self.path)
            self.dropped_partial = end < self.path.stat().st_size
        self._file = AppendFile(self.path, exclusive=not existed)
        self._ends: list[int] = []
        self._header_end = 0
        self.columns = COLUMNS
        if existed and end:  # rows go on in the file's own columns
            first = self.path.read_bytes().split(b"\n", 1)[0].decode("utf-8")
            self.columns = tuple(first.split("\t"))
        if existed:
            if self.dropped_partial or end == 0:
                self._file.truncate(end)
            if end == 0:
                self._file.write(HEADER.encode("utf-8"))
            self._ends = self._row_ends()
        else:
            self._file.write(HEADER.encode("utf-8"))
            fsync_dir(self.path.parent)
            self._header_end = len(HEADER.encode("utf-8"))

    def _row_ends(self) -> list[int]:
        raw = self.path.read_bytes()
        ends = [i + 1 for i, b in enumerate(raw) if b == 0x0A]
        self._header_end = ends[0]
        return ends[1:]

    def append(self, row: TrialRow) -> None:
        line = row.to_line(self.columns).encode("utf-8")
        try:
            self._file.write(line)
        except LogWriteError:
            self._drop_torn_tail()
            raise
        self._ends.append(self._file.size())
        self.rows.append(row)

    def resync(self) -> None:
        """Take the rows from the file again, not from memory.

        A stop signal can land between a row reaching the disk and its bookkeeping here;
        whoever writes the rows still owed after an interrupt must start from the file,
        or that row would be written twice."""
        rows, end = read_rows(self.path)
        if end and end < self._file.size():
            self._file.truncate(end)
        self.rows = rows
        if end:
            self._ends = self._row_ends()

    def _drop_torn_tail(self) -> None:
        """After a failed append, cut what of it reached the file (best effort)."""
        end = self._ends[-1] if self._ends else self._header_end
        with contextlib.suppress(LogWriteError, OSError):
            if self._file.size() > end:
                self._file.truncate(end)

    def remove_last(self) -> TrialRow:
        if not self.rows:
            raise InputError("the trial log has no row to remove", where=str(self.path))
        self._ends.pop()
        self._file.truncate(self._ends[-1] if self._ends else self._header_end)
        return self.rows.pop()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TrialLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __iter__(self) -> Iterator[TrialRow]:
        return iter(self.rows)
