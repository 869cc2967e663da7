"""A pad picker on the forearm drawing, showing what each pad is doing now.

One widget (a :class:`CellMap`), rendered in ``render()``. Each cell shows the pad
number, or its amplitude while it stimulates. The anodes are electrodes of their own, not
matrix pads: drawn apart, below the dorsal matrices, by channel; the matrix position of an
anode channel's number is unconnected (a grey dot) and cannot be picked.
Arrow keys move, Enter or a click picks (``CellMap.Picked``).
"""

from __future__ import annotations

from collections.abc import Mapping

from rich.style import Style

from psychotact.model.forearm import COLS, ELECTRODES, ROWS, pad_id_at
from psychotact.tui.widgets.cellmap import Cell, CellMap, Label

_PAD_W, _PAD_STEP = 6, 7
_ORIGIN = {"V1": (0, 2), "V2": (30, 2), "D1": (0, 9), "D2": (30, 9)}
_TITLES = {"V1": "V1 (volar)", "V2": "V2 (volar)", "D1": "D1 (dorsal)", "D2": "D2 (dorsal)"}


class PadPicker(CellMap):
    """Pads 1-64 on the four matrices; ``show`` updates what they are doing."""

    def __init__(
        self,
        anodes: tuple[int, ...] = (),
        *,
        name: str | None = None,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self.anodes = frozenset(anodes)
        self.unconnected: frozenset[int] = frozenset()  # positions no channel reaches
        self.active: Mapping[int, float] = {}
        self.caps: Mapping[int, float] = {}

    def show(self, active: Mapping[int, float], anodes: tuple[int, ...] | None = None) -> None:
        changed = dict(active) != dict(self.active)
        self.active = dict(active)
        relayout = False
        if anodes is not None and frozenset(anodes) != self.anodes:
            self.anodes, changed = frozenset(anodes), True
            relayout = True  # the anode line below the matrices changed
        if changed:
            self.refresh(layout=relayout)

    def layout_cells(self) -> list[Cell]:
        cells = []
        for e in ELECTRODES:
            x0, y0 = _ORIGIN[e.name]
            for r in range(ROWS):
                for c in range(COLS):
                    key = pad_id_at(e.name, r, c)
                    cells.append(Cell(key=key, x=x0 + c * _PAD_STEP, y=y0 + r, width=_PAD_W))
        return cells

    def layout_labels(self) -> list[Label]:
        labels = [Label(0, 0, "FOREARM pads (hand end at the top)", "bold")]
        labels += [Label(x, y - 1, _TITLES[name], "bold") for name, (x, y) in _ORIGIN.items()]
        anodes = ", ".join(f"ch {a}" for a in sorted(self.anodes)) or "none known"
        labels.append(Label(0, _ORIGIN["D1"][1] + ROWS, f"anode electrodes: {anodes}", "grey70"))
        return labels

    def _off(self, key: int) -> bool:
        return key in self.anodes or key in self.unconnected

    def cell_text(self, key: int) -> str:
        if self._off(key):
            return "·"
        if key in self.active:
            return f"{self.active[key]:.1f}mA"
        return str(key)

    def cell_style(self, key: int) -> Style:
        if self._off(key):
            return Style(color="black", bgcolor="grey50")
        if key in self.active:
            return Style(color="black", bgcolor="#E69F00", bold=True)
        return Style(color="#56B4E9") if key <= 32 else Style(color="#CC79A7")

    def action_pick(self) -> None:
        if not self._off(self.cursor):
            super().action_pick()
