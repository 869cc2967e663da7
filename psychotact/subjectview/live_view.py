"""The live view: the hand's 64 sensors and the forearm's 64 pads, lit when active.

Both apps draw it (the experimenter's and the subject's, which is the lower layer, so it
lives here). One widget, one ``render()``: it polls its callables on a timer (25 Hz by
default) and repaints only when something changed, so the UI never gets a
message per sample. Contacts and pads are polled at that rate; the status
line and the noise, which change all the time (a frame counter) or hardly
ever, only every ``SLOW_S``: a counter repainting the whole view 25 times a
second would keep the UI busy while the e-skin streams, and a key would wait
behind it. The hand's and the forearm's cells are rendered again only when
what they show changed. Reusable: give it callables for the current sensor
contacts and active pads (a live pipeline, a replayed trial, a test).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Iterable, Sequence
from itertools import islice

from rich.text import Text
from textual.widget import Widget

from psychotact.model.default_mapping import default_mapping
from psychotact.model.forearm import COLS, ELECTRODES, ROWS, Role, pad_id_at
from psychotact.model.hand import DIGITS, N_SENSORS, REGION_LAYOUT, Region, region_sensors
from psychotact.model.mapping import Mapping

# Sensor 1 first; a list or an array (only iterated).
ContactsFn = Callable[[], Iterable[bool]]
PadsFn = Callable[[], Collection[int]]
NoiseFn = Callable[[], "Iterable[float] | None"]

_ON_SENSOR = "bold black on green"
_ON_PAD = "bold black on yellow"
_OFF = "grey50"
_BAD = "bold white on red"
_ANODE = "black on grey70"
SLOW_S = 0.5  # status line and noise: polled this often


def odd_sensors(noise_v: Sequence[float]) -> frozenset[int]:
    """Sensors with odd baseline noise: dead (< 0.1x the median) or noisy (> 5x)."""
    vals = sorted(noise_v)
    med = vals[len(vals) // 2] if vals else 0.0
    return frozenset(i + 1 for i, v in enumerate(noise_v) if v > 5 * med or v < 0.1 * med)


# a line is built as runs of (text, style), merged into few spans at the end: Textual
# resolves every span's style on every repaint, and a cell per span made a repaint
# of this view cost tens of milliseconds of the UI's time
Run = tuple[str, str]
_FG_ONLY = frozenset({"", _OFF})  # styles under which blanks look like unstyled blanks


def _text(runs: Iterable[Run]) -> Text:
    """One line; neighbouring runs of one style, and blanks beside a foreground-only
    style, become one span (the same on screen)."""
    out = Text()
    text, style = "", ""
    for t, st in runs:
        if st == style or (not t.strip() and style in _FG_ONLY and st in _FG_ONLY):
            text += t
            continue
        if not text.strip() and style in _FG_ONLY and st in _FG_ONLY:
            text, style = text + t, st
            continue
        if text:
            out.append(text, style or None)
        text, style = t, st
    if text:
        out.append(text, style or None)
    return out


def _region_rows(region: Region, cell: Callable[[int], tuple[str, str]]) -> list[list[Run]]:
    layout = REGION_LAYOUT[region]
    where = dict(zip(layout, region_sensors(region), strict=True))
    n_rows = max(r for r, _ in layout) + 1
    n_cols = max(c for _, c in layout) + 1
    rows = []
    for r in range(n_rows):
        line: list[Run] = []
        for c in range(n_cols):
            sid = where.get((r, c))
            if sid is None:
                line.append(("    ", ""))
            else:
                line.append(cell(sid))
                line.append((" ", ""))
        rows.append(line)
    return rows


def _width(runs: list[Run]) -> int:
    return sum(len(t) for t, _ in runs)


def _side_by_side(blocks: list[tuple[str, list[list[Run]]]], gap: int = 2) -> list[Text]:
    widths = [max([len(title), *(_width(r) for r in rows)]) for title, rows in blocks]
    height = max(len(rows) for _, rows in blocks)
    out = [
        Text(
            "".join(title.ljust(w + gap) for (title, _), w in zip(blocks, widths, strict=True)),
            "bold",
        )
    ]
    for i in range(height):
        line: list[Run] = []
        for (_, rows), w in zip(blocks, widths, strict=True):
            cell = rows[i] if i < len(rows) else []
            line.extend(cell)
            line.append((" " * (w + gap - _width(cell)), ""))
        out.append(_text(line))
    return out


class LiveView(Widget):
    DEFAULT_CSS = """
    LiveView { height: auto; min-height: 18; padding: 0 1; }
    """

    def __init__(
        self,
        contacts: ContactsFn,
        pads: PadsFn,
        status: Callable[[], str] | None = None,
        mapping: Mapping | None = None,
        fps: float = 25.0,
        noise: NoiseFn | None = None,
        *,
        name: str | None = None,
        id: str | None = None,
        classes: str | None = None,
    ) -> None:
        super().__init__(name=name, id=id, classes=classes)
        self._contacts_fn, self._pads_fn, self._status_fn = contacts, pads, status
        self._noise_fn = noise
        self._noise: tuple[float, ...] | None = None
        # sensor cells show the baseline noise (mV) instead of the sensor ids
        self.show_noise = False
        self.mapping = mapping or default_mapping()
        self.fps = fps
        self._lit: frozenset[int] = frozenset()
        self._pads: frozenset[int] = frozenset()
        self._status = ""
        self._slow_at = -SLOW_S  # when the status and noise were last polled
        self._hand_text: tuple[object, list[Text]] | None = None  # (what it shows, lines)
        self._odd_sensors: frozenset[int] = frozenset()
        self._arm_text: tuple[object, list[Text]] | None = None
        self.repaints = 0

    def on_mount(self) -> None:
        self.poll()
        self.set_interval(1.0 / self.fps, self.poll)

    def poll(self) -> None:
        """Read the callables (the slow ones every ``SLOW_S``); repaint only on a change.
        Hidden (the session screen outside familiarization), it reads nothing, 25 times a
        second on the UI thread for a view nobody sees, and shows nothing lit."""
        if not self.display:
            self._lit = self._pads = frozenset()
            return
        contacts = self._contacts_fn()
        lit = frozenset(i + 1 for i, on in enumerate(islice(contacts, N_SENSORS)) if on)
        pads = frozenset(self._pads_fn())
        status, noise = self._status, self._noise
        now = time.monotonic()
        if now - self._slow_at >= SLOW_S:
            self._slow_at = now
            status = self._status_fn() if self._status_fn else ""
            raw = self._noise_fn() if self._noise_fn else None
            noise = None if raw is None else tuple(round(float(v), 5) for v in raw)
        if (lit, pads, status, noise) != (self._lit, self._pads, self._status, self._noise):
            self._lit, self._pads, self._status, self._noise = lit, pads, status, noise
            self.repaints += 1
            self.refresh()

    @property
    def lit_sensors(self) -> frozenset[int]:
        return self._lit

    @property
    def lit_pads(self) -> frozenset[int]:
        return self._pads

    def toggle_noise(self) -> None:
        self.show_noise = not self.show_noise
        self.refresh()

    def _sensor_cell(self, sid: int) -> tuple[str, str]:
        if self.show_noise and self._noise is not None:
            mv = 1000.0 * self._noise[sid - 1]
            bad = sid in self._odd_sensors
            text = f"{mv:3.1f}" if mv < 9.95 else f"{min(mv, 999):3.0f}"
            return text, _BAD if bad else (_ON_SENSOR if sid in self._lit else _OFF)
        return f"{sid:>3}", _ON_SENSOR if sid in self._lit else _OFF

    def _hand(self) -> list[Text]:
        shows = (self._lit, self.show_noise, self._noise)
        if self._hand_text is None or self._hand_text[0] != shows:
            regions = [*DIGITS, Region.PALM]
            self._odd_sensors = odd_sensors(self._noise) if self._noise is not None else frozenset()
            lines = _side_by_side([(r.value, _region_rows(r, self._sensor_cell)) for r in regions])
            self._hand_text = (shows, lines)
        return self._hand_text[1]

    def _arm(self) -> list[Text]:
        shows = (self._pads, id(self.mapping))
        if self._arm_text is None or self._arm_text[0] != shows:
            self._arm_text = (shows, self._arm_lines())
        return self._arm_text[1]

    def _arm_lines(self) -> list[Text]:
        arm_blocks: list[tuple[str, list[list[Run]]]] = []
        forearm = self.mapping.forearm
        for e in ELECTRODES:
            rows = []
            for r in range(ROWS):
                line: list[Run] = []
                for c in range(COLS):
                    pid = pad_id_at(e.name, r, c)
                    if forearm.pad(pid).role == Role.UNCONNECTED:
                        line.append(("  .", _OFF))
                    else:
                        line.append((f"{pid:>3}", _ON_PAD if pid in self._pads else _OFF))
                    line.append((" ", ""))
                rows.append(line)
            arm_blocks.append((f"{e.name} ({e.side.value})", rows))
            if e.name == "D1":  # the anode electrodes sit apart, between the dorsal matrices
                anodes = [[(f"{a.name:<3}", _ANODE)] for a in forearm.anode_electrodes]
                arm_blocks.append(("anode", anodes or [[("none", "bold red")]]))
        return _side_by_side(arm_blocks)

    def render(self) -> Text:
        hand, arm = self._hand(), self._arm()
        out = Text()
        title = f"Hand: {len(self._lit)} of {N_SENSORS} sensors in contact"
        if self.show_noise:
            title += "  (baseline noise, mV" + (
                "; red: dead or noisy)" if self._noise else ": not measured yet)"
            )
        out.append(title + "\n", "bold")
        for line in hand:
            out.append_text(line)
            out.append("\n")
        out.append(f"\nForearm: {len(self._pads)} pads on\n", "bold")
        for line in arm:
            out.append_text(line)
            out.append("\n")
        if self._status:
            out.append("\n" + parts_to_width(self._status, self.content_size.width), "italic")
        return out


def parts_to_width(line: str, width: int, sep: str = "  |  ") -> str:
    """``line``'s ``sep``-joined parts, as many to a line as fit ``width`` (0: all on one):
    at 100 columns the e-skin's status broke inside a part ("... |  loop" above "latency
    p50 0.40 ms"). A part wider than ``width`` is left to wrap by itself."""
    if width <= 0:
        return line
    lines: list[str] = []
    for part in line.split(sep):
        if lines and len(lines[-1]) + len(sep) + len(part) <= width:
            lines[-1] += sep + part
        else:
            lines.append(part)
    return "\n".join(lines)
