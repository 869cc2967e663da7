"""A line of "key Title" items that wraps between items, never inside one.

A Static wraps at any space, so at 100 columns the dashboard's list of destinations
broke "t Study / session" in two. Here each item stays whole on one line.
"""

from __future__ import annotations

from collections.abc import Sequence

from textual.content import Content
from textual.geometry import Size
from textual.widget import Widget

GAP = "   "


def pack(items: Sequence[Content], width: int, gap: str = GAP) -> list[Content]:
    """Items on lines of at most ``width`` cells, greedily; an item wider than that is alone."""
    lines: list[list[Content]] = []
    used = 0
    for item in items:
        if lines and used + len(gap) + item.cell_length <= width:
            lines[-1].append(item)
            used += len(gap) + item.cell_length
        else:
            lines.append([item])
            used = item.cell_length
    return [Content(gap).join(line) for line in lines] or [Content("")]


class KeyLine(Widget):
    DEFAULT_CSS = """
    KeyLine { height: auto; }
    """

    def __init__(
        self, markup: Sequence[str], *, id: str | None = None, classes: str | None = None
    ) -> None:
        super().__init__(id=id, classes=classes)
        self.items = [Content.from_markup(m) for m in markup]

    def _lines(self, width: int) -> list[Content]:
        return pack(self.items, max(1, width))

    def get_content_width(self, container: Size, viewport: Size) -> int:
        return Content(GAP).join(self.items).cell_length

    def get_content_height(self, container: Size, viewport: Size, width: int) -> int:
        return len(self._lines(width))

    def render(self) -> Content:
        return Content("\n").join(self._lines(self.content_size.width))
