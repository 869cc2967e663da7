"""Numbers are numbers: models read from files take no ``true`` for 1 and no ``"5"`` for 5.

Pydantic's default (lax) mode turns ``global_cap_ma = true`` into 1.0 mA and
``repetitions = "5"`` into 5, and takes ``nan`` and ``inf``. A setting or protocol
written that way is a mistake to point at, not to guess. ``StrictNumbers`` is a base
for such models: a number field (int, float, a Literal of numbers, or a
tuple or list of them, optional or not) refuses booleans and text, floats must be
finite, and a text field (str, Path) refuses booleans and numbers.

Text from the environment or a form is converted once, by ``number_from_text``,
before validation, so only real numbers reach the model.
"""

from __future__ import annotations

import types
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator


def _numeric(annotation: Any) -> str | None:
    """'int' or 'float' when the field holds numbers (or a sequence of them), else None."""
    origin = get_origin(annotation)
    if annotation is bool:
        return None
    if annotation in (int, float):
        return annotation.__name__
    if origin is Literal:
        args = get_args(annotation)
        if args and all(type(a) in (int, float) for a in args):
            return "int" if all(type(a) is int for a in args) else "float"
        return None
    if origin in (Union, types.UnionType):
        kinds = {_numeric(a) for a in get_args(annotation) if a is not type(None)}
        return kinds.pop() if len(kinds) == 1 else None
    if origin in (tuple, list, frozenset, set):
        kinds = {_numeric(a) for a in get_args(annotation) if a is not Ellipsis}
        return kinds.pop() if len(kinds) == 1 else None
    return None


def _refuse(value: Any) -> str | None:
    if isinstance(value, bool):
        return f"give a number, not {str(value).lower()} (true/false is not a number)"
    if isinstance(value, str):
        return f"give a number, not the text {value[:40]!r}"
    return None


def check_numbers(annotation: Any, value: Any) -> Any:
    """``value`` unchanged, or ValueError when a number field got a boolean or text."""
    if _numeric(annotation) is None:
        return value
    items = value if isinstance(value, (list, tuple, set, frozenset)) else (value,)
    for item in items:
        problem = _refuse(item)
        if problem:
            raise ValueError(problem)
    return value


def _textual(annotation: Any) -> bool:
    if annotation in (str, Path):
        return True
    if get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in get_args(annotation) if a is not type(None)]
        return bool(args) and all(a in (str, Path) for a in args)
    return False


def check_text(annotation: Any, value: Any) -> Any:
    """``value`` unchanged, or ValueError when a text field (str, Path) got a boolean or number."""
    if _textual(annotation) and isinstance(value, (bool, int, float)):
        shown = str(value).lower() if isinstance(value, bool) else repr(value)
        raise ValueError(f"give text in quotes, not {shown}")
    return value


class StrictNumbers(BaseModel):
    model_config = ConfigDict(allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _numbers_are_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if field is None:
            return value
        return check_text(field.annotation, check_numbers(field.annotation, value))


def number_from_text(annotation: Any, text: str) -> Any:
    """Text for a number field as an int or float (unchanged when it is not a number field,
    or not a number: the model then says what is wrong)."""
    kind = _numeric(annotation)
    if kind is None:
        return text
    stripped = text.strip()
    try:
        return int(stripped) if kind == "int" else float(stripped)
    except ValueError:
        if kind == "int":
            try:
                as_float = float(stripped)
            except ValueError:
                return text
            return int(as_float) if as_float.is_integer() else as_float
        return text
