"""Numbers are numbers, counts are whole numbers and switches are booleans, whatever
pydantic's lax mode takes.

Why: lax validation reads `episodes: true` as 1 episode, `episodes: "2"` and `episodes: 2.0`
as 2, `radial_um: "5"` as 5, `hayati: "false"` as False and a `true` length as 1.0 m: typos
(or a quoted value) a user should hear about, not a run that means something else. One kind
of string still is a number where a float belongs: exponent notation without a dot or a
signed exponent (`1.5e5`, `1e-3`), which PyYAML (YAML 1.1) reads as a string although every
user means the number. Only number fields convert it: an id or a name `1e3` stays text."""

from __future__ import annotations

import numbers
import re
import types
import typing
from typing import Any

from pydantic import BaseModel

from fleetcal.cells.errors import echo


def _members(annotation: Any) -> list[Any]:
    """The annotations a union admits, each with its Annotated metadata taken off."""
    origin = typing.get_origin(annotation)
    if origin is typing.Union or origin is types.UnionType:
        return [m for a in typing.get_args(annotation) for m in _members(a)]
    if origin is typing.Annotated:
        return _members(typing.get_args(annotation)[0])
    return [annotation]


def _kinds(annotation: Any) -> set[type]:
    """The plain types an annotation admits (int, float, bool, ...)."""
    return {m for m in _members(annotation) if isinstance(m, type)}


def _items(annotation: Any) -> set[type]:
    """The plain types of a list's or tuple's items (tuple[float, float, float] -> {float})."""
    out: set[type] = set()
    for m in _members(annotation):
        if typing.get_origin(m) in (list, tuple):
            out |= {k for a in typing.get_args(m) if a is not ... for k in _kinds(a)}
    return out


def _is_switch(annotation: Any) -> bool:
    """bool, or bool | None: nothing else (a mapping or a list) is allowed in its place."""
    members = _members(annotation)
    return bool(members) and all(m in (bool, type(None)) for m in members)


#: what PyYAML leaves a string but means a float: 1.5e5, 1e-3, .5e3, -2E+4
_EXPONENT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$")


def _as_float(value: Any, kinds: set[type]) -> Any:
    """value, or the float an exponent-notation string in a float field means."""
    if isinstance(value, str) and float in kinds and str not in kinds and _EXPONENT.match(value):
        return float(value.replace("_", ""))
    return value


def _bent(value: Any, kinds: set[type], switch: bool = False) -> str | None:
    """What a lax reading would bend value into, or None when it is a plain value of kinds."""
    if value is None or str in kinds:
        return None  # None is the field's own business; a union with text takes text
    if switch:  # "false" and 1 are not booleans
        return None if isinstance(value, bool) else "a boolean (true or false)"
    if bool in kinds or not kinds & {int, float}:
        return None
    whole = int in kinds and float not in kinds
    if isinstance(value, bool | str):
        return "an integer" if whole else "a number"
    if whole and not isinstance(value, numbers.Integral):
        return "an integer"
    return None


def refuse_lax_numbers(model: type[BaseModel], data: Any) -> Any:
    """A `mode="before"` check: a bool or a string where a number is expected (also as a
    list's or a tuple's item), a float where a whole number is, or anything but true or
    false for a switch, raises naming the key."""
    if not isinstance(data, dict):
        return data
    out = dict(data)
    for key, value in data.items():
        field = model.model_fields.get(key) if isinstance(key, str) else None
        if field is None:
            continue
        kinds = _kinds(field.annotation)
        value = out[key] = _as_float(value, kinds)
        want = _bent(value, kinds, _is_switch(field.annotation))
        if want is None and isinstance(value, list | tuple):
            item_kinds = _items(field.annotation)
            items = [_as_float(v, item_kinds) for v in value]
            out[key] = type(value)(items)
            want = next((w for w in (_bent(v, item_kinds) for v in items) if w), None)
            if want is not None:
                raise ValueError(f"{key}: expected {want} in every item, got {echo(list(value))}")
        if want is not None:
            raise ValueError(f"{key}: expected {want}, got {echo(value)}")
    return out
