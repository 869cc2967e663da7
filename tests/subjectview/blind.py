"""The blind, as a check on what a subject's screen says (shared by the unit and end-to-end tests)."""

from __future__ import annotations

from psychotact.model.protocol import Protocol

QUESTION = "Which was it?"


def names_class(text: str, protocol: Protocol, class_id: str, options_line: str) -> bool:
    """Whether ``text`` names the class anywhere but in the full list of options."""
    c = protocol.stim_class(class_id)
    for line in text.split("\n"):
        if line == options_line:
            continue  # every class with its key: names all, reveals none
        if c.label.lower() in line.lower():
            return True
    return False


def options_line(protocol: Protocol) -> str:
    return "   ".join(f"{c.key} {c.label}" for c in protocol.classes)
