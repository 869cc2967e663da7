"""liblsl's own log on the terminal: its warnings and errors, not its two INFO lines.

When it starts, liblsl prints "Configuration loaded from ..." and its build to stderr
at INFO. Its one supported knob is ``[log] level`` in its configuration file
(``lsl_api.cfg``; -1: warnings and errors). So psychotact hands liblsl the configuration
it would have read itself (``$LSLAPICFG``, ``./lsl_api.cfg``, ``~/lsl_api/lsl_api.cfg``,
``/etc/lsl_api/lsl_api.cfg``, first readable) with that setting added: the lab's network
settings stay as they are. A lab file with a ``[log]`` section of its own is left alone,
and so is a ``$LSLAPICFG`` that cannot be read (liblsl says so itself).
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path
from types import ModuleType

LOG_LEVEL = -1  # liblsl (loguru) verbosity: -3 fatal, -2 errors, -1 warnings, 0 info
SEARCHED = ("lsl_api.cfg", "~/lsl_api/lsl_api.cfg", "/etc/lsl_api/lsl_api.cfg")
_LOG_SECTION = re.compile(r"^\s*\[\s*log\s*\]", re.IGNORECASE | re.MULTILINE)

log = logging.getLogger(__name__)
_applied = False


def quieted(lab_config: str) -> str | None:
    """The configuration to give liblsl, or None where the lab's file says how to log."""
    if _LOG_SECTION.search(lab_config):
        return None
    head = f"{lab_config.rstrip()}\n\n" if lab_config.strip() else ""
    return f"{head}[log]\nlevel = {LOG_LEVEL}\n"


def lab_config() -> tuple[str, str] | None:
    """(the file liblsl would read, its text), ("", "") for none, None to leave liblsl be."""
    named = os.environ.get("LSLAPICFG")
    candidates = ([named] if named else []) + list(SEARCHED)
    for name in candidates:
        path = Path(name).expanduser()
        try:
            return str(path), path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            return None
        except OSError:
            if name == named:
                return None  # liblsl's own error line: "LSLAPICFG file ... not found"
    return "", ""


def quiet_liblsl(pylsl: ModuleType) -> None:
    """Before liblsl's first use in this process (later it has read its configuration)."""
    global _applied
    if _applied:
        return
    _applied = True
    found = lab_config()
    content = quieted(found[1]) if found is not None else None
    if found is None or content is None:
        return
    try:
        pylsl.set_config_content(content)
    except (AttributeError, NotImplementedError):  # liblsl before 1.17.7: its INFO lines stay
        return
    log.debug("liblsl: configuration %s, its log at warnings and errors", found[0] or "defaults")
