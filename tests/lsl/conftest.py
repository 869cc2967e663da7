"""LSL tests stream on this machine only: liblsl reads its configuration once per process,
from $LSLAPICFG, so it is set before any test here runs (and for the sessions they start)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

# Machine scope: resolve on loopback multicast and 127.0.0.1 only; no IPv6; fatal errors only in the log.
LSL_CONFIG = """\
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
KnownPeers = {127.0.0.1}
[log]
level = -3
"""

_folder = tempfile.mkdtemp(prefix="psychotact-lsl-")
atexit.register(shutil.rmtree, _folder, True)
_cfg = Path(_folder) / "lsl_api.cfg"
_cfg.write_text(LSL_CONFIG, encoding="utf-8")
os.environ["LSLAPICFG"] = str(_cfg)
