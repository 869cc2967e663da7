"""psychotact: electrotactile psychophysics for upper-limb prosthetics research."""

import logging

__version__ = "0.1.0"

# Quiet unless psychotact.debuglog.setup (the command line) says where records go.
logging.getLogger(__name__).addHandler(logging.NullHandler())
