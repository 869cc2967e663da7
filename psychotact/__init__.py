"""psychotact: electrotactile psychophysics for upper-limb prosthetics research."""

__version__ = "0.1.0"
