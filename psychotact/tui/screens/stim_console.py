"""The stimulator console: connect, see identity, battery and link, pulse one pad, all off.

Everything goes through the app's shared driver (``app.stimulator``), claimed with the
selected subject's caps and anodes as every path claims them (``calibration.known``: a
discomfort answered a moment ago in an unfinished calibration counts; without a subject,
the default mapping's anode and unconnected channels): values are checked against the
device limits and caps before anything is sent, and the emergency key (F12) stops it
from here as from every screen. The claim, the stop and the rearm (``a``, as on every
screen that stimulates; its wait for the stop sequence is a worker's, so F12 is never held
up by it) are the screen's :class:`ScreenStimulator`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.markup import escape
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.widgets import Input, Label, Static

from psychotact.calibration.known import subject_caps
from psychotact.errors import PsychotactError
from psychotact.model.default_mapping import default_mapping
from psychotact.model.forearm import pad_position
from psychotact.stim.claims import Claim
from psychotact.tui.base import AppScreen
from psychotact.tui.screen_stimulator import REARM_WAY, RearmEnded, ScreenStimulator
from psychotact.tui.widgets.cellmap import CellMap
from psychotact.tui.widgets.footer import REARM_BINDING, StopFooter
from psychotact.tui.widgets.forearm_grid import PadPicker
from psychotact.tui.widgets.header import AppHeader

if TYPE_CHECKING:
    from psychotact.stim.driver import Stimulator
    from psychotact.tui.base import BaseApp

REFRESH_S = 0.1
TRAFFIC_LINES = 16
NARROW = 150  # below this many columns the traffic goes under the controls


def parse_number(text: str, what: str, *, integer: bool = False) -> float:
    """A number typed by a person: '2.5' (or '2,5'); raises ValueError with a reason."""
    cleaned = text.strip().replace(",", ".")
    try:
        value = int(cleaned) if integer else float(cleaned)
    except ValueError:
        kind = "a whole number" if integer else "a number"
        raise ValueError(f"{what}: {text.strip()!r} is not {kind}") from None
    if value != value:  # nan
        raise ValueError(f"{what}: not a number")
    return value


def traffic_text(lines: list[str]) -> Text:
    """Log lines without the wall-clock stamp, one screen line each."""
    out = Text(no_wrap=True, overflow="ellipsis")
    for i, line in enumerate(lines):
        _, _, rest = line.partition(" ")  # drop the ISO time; keep clock seconds and text
        out.append(("\n" if i else "") + rest)
    return out


class ValueInput(Input):
    """One of the console's values. While the console is stopped its rearm key rearms,
    whichever widget has focus: Textual takes out of the key bindings every key an input
    would type, so `a` typed a letter into the value and the stop stood."""

    def check_consume_key(self, key: str, character: str | None) -> bool:
        if key == REARM_BINDING.key and self.screen.check_action(REARM_BINDING.action, ()):
            return False
        return super().check_consume_key(key, character)


class StimConsoleScreen(AppScreen[None]):
    DEFAULT_CSS = """
    StimConsoleScreen #console-body { height: 1fr; }
    StimConsoleScreen #pads-panel { width: 62; }
    StimConsoleScreen #side { width: 1fr; height: 1fr; layout: horizontal; }
    StimConsoleScreen #controls-panel { width: 48; }
    StimConsoleScreen #traffic-panel { width: 1fr; }
    StimConsoleScreen.-narrow #side { layout: vertical; }
    StimConsoleScreen.-narrow #controls-panel { width: 1fr; height: auto; }
    StimConsoleScreen Grid { grid-size: 2; grid-columns: 14 1fr; grid-rows: 1; height: auto; }
    StimConsoleScreen #traffic {
        color: $text-muted; text-wrap: nowrap; text-overflow: ellipsis; height: 1fr;
    }
    """
    # Not DEFAULT_CSS: the app's .panel (height: auto) wins over that, so the traffic ran
    # off the bottom of a 100x30 screen, its newest lines first.
    CSS = """
    StimConsoleScreen #traffic-panel { height: 1fr; }
    """
    BINDINGS = [
        REARM_BINDING,
        Binding("f5", "pulse", "Pulse pad"),
        Binding("f6", "all_off", "All off"),
        Binding("f7", "connect", "Connect"),
        Binding("escape", "app.pop_screen", "Back"),
    ]

    def __init__(self, app: BaseApp) -> None:
        super().__init__(app)
        self.pad = 1
        self.unconnected: frozenset[int] = frozenset()  # the subject's, besides the anodes'
        # the claim on the app's driver, while shown; its stop and rearm
        self.seat: ScreenStimulator[Claim[Stimulator]] = ScreenStimulator(
            self, "on the stimulator console", Claim.release, lambda claim: claim.stim
        )
        self._tried: Stimulator | None = None  # the driver last claimed (or tried)
        self._shown_stopped = False  # the footer's rearm key, as last shown
        self.message = "pick a pad (arrows, Enter or click), set the values, F5 pulses it"

    def compose(self) -> ComposeResult:
        stim = self.papp.stimulator
        width = stim.profile.defaults.width_us if stim else 100
        freq = stim.profile.defaults.frequency_hz if stim else 30
        yield AppHeader()
        with Horizontal(id="console-body"):
            with Vertical(classes="panel", id="pads-panel"):
                yield PadPicker(id="pads")
                yield Static(id="pad-info")
            with Vertical(id="side"):
                with Vertical(classes="panel", id="controls-panel"):
                    yield Label("Stimulator", classes="title")
                    with Grid():
                        for label, wid, value in (
                            ("URL", "url", self.papp.stimulators.url),
                            ("amplitude mA", "amp", "1.0"),
                            ("width µs", "width", str(width)),
                            ("frequency Hz", "freq", str(freq)),
                            ("pulse ms", "ms", "500"),
                        ):
                            yield Label(label)
                            yield ValueInput(value, id=wid, compact=True)
                    yield Static(id="identity")
                    yield Static(id="status")
                with Vertical(classes="panel", id="traffic-panel"):
                    yield Label("Traffic (>sent <received !event)", classes="title")
                    yield Static(id="traffic")
        yield StopFooter()

    def on_resize(self) -> None:
        self.set_class(self.size.width < NARROW, "-narrow")

    def on_mount(self) -> None:
        self.set_class(self.size.width < NARROW, "-narrow")
        self._claimed()
        self.seat.attach(self._stopped_here)  # every stop of the app reaches it
        self.set_interval(REFRESH_S, self.refresh_view, name="console refresh")
        self.refresh_view()
        self.query_one(PadPicker).focus()

    def on_unmount(self) -> None:
        # no rearm after the console has gone; all off, the claim dropped (no wait for the box)
        self.seat.detach()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action == "rearm":
            return self.seat.stopped  # the footer offers it exactly while it is needed
        return True

    def _stopped_here(self) -> None:
        self.message = self.seat.stop_text()

    def _claimed(self) -> Stimulator | None:
        """The app's driver, claimed with the selected subject's caps and anodes as they
        are now (claimed again after a reconnect); None if not connected, or if the
        subject's files cannot be read (then said: nothing is driven)."""
        stim, subject = self.papp.stimulator, self.papp.selected_subject
        self._tried = stim
        if stim is None:
            return None
        who = f"sub-{subject}" if subject else "no subject (the default mapping)"
        try:
            mapping = self.papp.store.mapping(subject) if subject else default_mapping()
            caps = subject_caps(self.papp.store, subject, mapping, self.papp.settings.global_cap_ma)
        except PsychotactError as e:
            self.message = f"[red]{escape(f'{who}: {e}; nothing is driven')}[/red]"
            return None
        forearm = mapping.forearm
        claim = self.seat.held.get()
        if claim is not None and claim.stim is stim:
            claim.set_caps(caps)  # the subject's records as they are now
            return stim
        if claim is not None:
            claim.release()  # the driver before a reconnect
        self.seat.held.put(stim.claim(caps, forearm.anodes, "the stimulator console"))
        self.unconnected = frozenset(forearm.unconnected) - frozenset(forearm.anodes)
        self.query_one(PadPicker).unconnected = self.unconnected
        anodes = ", ".join(map(str, forearm.anodes)) or "none"
        self.message = escape(f"{who}: anode channels {anodes}")
        return stim

    # -- view ------------------------------------------------------------------------
    def refresh_view(self) -> None:
        stim = self.papp.stimulator
        if stim is not None and stim is not self._tried:
            self._claimed()  # connected, or connected again: claim that driver
        if self.seat.stopped != self._shown_stopped:  # the footer's rearm key follows
            self._shown_stopped = self.seat.stopped
            self.refresh_bindings()
        picker = self.query_one(PadPicker)
        lines = [escape(self.papp.stimulator_label)]
        traffic: Text | str = ""
        if stim is not None:
            st = stim.state
            picker.show({p: d.amp_ma for p, d in st.active.items()}, stim.anodes)
            ident = st.identity
            if ident:
                lines.append(escape(f"reply: {ident.connection}"))
                lines.append(escape(f"hardware: {ident.hardware or '-'}"))
                lines.append(escape(f"firmware: {ident.firmware or '-'}"))
            # one fact a line: two to a line wrapped at 100 columns, "global cap: 6" above "mA"
            lines.append(f"frequency: {st.frequency_hz} Hz")
            lines.append(f"global cap: {stim.caps.global_cap_ma:g} mA")
            if st.last_error:
                lines.append(f"[red]{escape(f'last error: {st.last_error}')}[/red]")
            if st.messages:  # the box's own words may hold brackets: Re:[...]
                lines.append(escape(f"device said: {st.messages[-1]}"))
            # the newest lines that fit: the panel cut off the last of 16 at 100x30, so it
            # looked current while it was stale
            shown = self.query_one("#traffic", Static).size.height or TRAFFIC_LINES
            traffic = traffic_text(list(stim.traffic.tail)[-shown:])
        self.query_one("#identity", Static).update("\n".join(lines))
        self.query_one("#traffic", Static).update(traffic, layout=False)
        self.query_one("#status", Static).update(self.message)
        self._update_pad_info()

    def _update_pad_info(self) -> None:
        stim = self.papp.stimulator
        electrode, row, col = pad_position(self.pad)
        text = f"pad {self.pad}: {electrode} row {row} column {col}"
        if stim is not None:
            text += f", cap {stim.caps.cap_for(self.pad):g} mA"
        self.query_one("#pad-info", Static).update(text)

    def say(self, text: str, error: bool = False) -> None:
        self.message = f"[red]{escape(text)}[/red]" if error else escape(text)
        self.query_one("#status", Static).update(self.message)

    # -- events ------------------------------------------------------------------------
    def on_cell_map_picked(self, event: CellMap.Picked) -> None:
        self.pad = event.key
        self._update_pad_info()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        if event.input.id == "url":
            self.action_connect()
        else:
            self.action_pulse()

    # -- actions -----------------------------------------------------------------------
    def action_pulse(self) -> None:
        if self.papp.stimulator is None:
            self.say("not connected: F7 connects", error=True)
            return
        stim = self._claimed()
        if stim is None:
            self.query_one("#status", Static).update(self.message)
            return
        if self.seat.rearming:
            self.say("not sent: rearming; F5 pulses once it is done", error=True)
            return
        if self.seat.stopped:
            self.message = f"not sent: {self.seat.stop_text()}"
            self.query_one("#status", Static).update(self.message)
            return
        picker = self.query_one(PadPicker)
        pad = self.pad if self.focused is not picker else picker.cursor
        self.pad = pad
        if pad in self.unconnected:
            self.say(f"not sent: pad {pad} is unconnected in this subject's set-up", error=True)
            return
        try:
            amp = parse_number(self.query_one("#amp", Input).value, "amplitude")
            width = int(parse_number(self.query_one("#width", Input).value, "width", integer=True))
            freq = int(
                parse_number(self.query_one("#freq", Input).value, "frequency", integer=True)
            )
            ms = parse_number(self.query_one("#ms", Input).value, "pulse length")
            if freq != stim.state.frequency_hz:
                stim.set_frequency(freq)
            stim.pulse(pad, amp, width, ms)
        except ValueError as e:
            self.say(f"not sent: {e}", error=True)
            return
        except PsychotactError as e:
            self.say(f"not sent: {e}", error=True)
            return
        self.say(f"pulse: pad {pad} at {amp:g} mA, {width} µs, {freq} Hz for {ms:g} ms")

    def action_all_off(self) -> None:
        stim = self.papp.stimulator
        if stim is not None:
            stim.all_off()
            self.say("all off")

    def action_rearm(self) -> None:
        """After a stop; the wait for its sequence is a worker's, F12 stays live meanwhile."""
        if self.seat.rearm():
            self.say("rearming: waiting for the stop sequence")

    def on_rearm_ended(self, event: RearmEnded) -> None:
        self.seat.rearm_ended(event)
        if event.error is not None:
            self.say(event.error, error=True)
        elif event.rearmed:
            self.say("rearmed: stimulation allowed again")
        else:
            self.say(f"stopped while rearming: still stopped; {REARM_WAY}", error=True)

    def action_connect(self) -> None:
        url = self.query_one("#url", Input).value.strip()
        if not url:
            self.say("type a stimulator URL first", error=True)
            return
        self.seat.stopping()  # a rearm of the driver this replaces is called off
        self.papp.connect_stimulator(url)
        self.say(f"connecting to {url} ...")
