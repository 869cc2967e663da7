"""Undo/redo over immutable values, with a mark for "what is on disk"."""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class History(Generic[T]):
    def __init__(self, initial: T) -> None:
        self._undo: list[T] = []
        self._redo: list[T] = []
        self._current = initial
        self._saved: T | None = initial

    @property
    def current(self) -> T:
        return self._current

    @property
    def dirty(self) -> bool:
        """True when the current value differs from the last saved one."""
        return self._current != self._saved

    def do(self, value: T) -> None:
        if value == self._current:
            return
        self._undo.append(self._current)
        self._redo.clear()
        self._current = value

    def undo(self) -> bool:
        if not self._undo:
            return False
        self._redo.append(self._current)
        self._current = self._undo.pop()
        return True

    def redo(self) -> bool:
        if not self._redo:
            return False
        self._undo.append(self._current)
        self._current = self._redo.pop()
        return True

    def mark_saved(self) -> None:
        self._saved = self._current
