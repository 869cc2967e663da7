"""JSON read from files: nesting too deep for Python is malformed JSON like any other.

``json.loads`` recurses once per nested array or object: a file of a few thousand ``[``
raises RecursionError, which no ``except ValueError`` around a read catches. :func:`loads`
raises :class:`json.JSONDecodeError` (a ValueError) for it instead, so every reader's
handling of a malformed file covers a hostile one too.
"""

from __future__ import annotations

import json
from typing import Any


def loads(text: str | bytes) -> Any:
    try:
        return json.loads(text)
    except RecursionError:
        doc = text if isinstance(text, str) else text.decode("utf-8", "replace")
        raise json.JSONDecodeError("arrays or objects nested too deeply", doc, 0) from None
