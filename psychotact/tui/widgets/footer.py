"""The footer every screen uses: the emergency stop's key is always shown, never cut off.

Textual's footer lays keys out left to right and cuts what does not fit; the
app's F12 binding comes last, so on a narrow terminal it was the first to go.
Here it is docked at the right edge, outside the row of other keys.
"""

from __future__ import annotations

from textual.app import ComposeResult
from textual.widgets import Footer
from textual.widgets._footer import FooterKey

STOP_KEY = "f12"


class StopFooter(Footer):
    DEFAULT_CSS = """
    StopFooter FooterKey.-stop {
        dock: right;
        background: $error-darken-2;
        color: $text;
        text-style: bold;
    }
    StopFooter FooterKey.-stop .footer-key--key { background: $error; color: $text; }
    """

    def compose(self) -> ComposeResult:
        if not self._bindings_ready:
            return
        found = self.screen.active_bindings.get(STOP_KEY)
        if found is not None:
            _node, binding, enabled, _tooltip = found
            yield FooterKey(
                binding.key,
                self.app.get_key_display(binding),
                binding.description,
                binding.action,
                disabled=not enabled,
                classes="-stop",
            ).data_bind(compact=Footer.compact)
        yield from super().compose()
