"""Numbers are numbers, counts are whole numbers and switches are booleans, whatever
pydantic's lax mode takes.

Why: lax validation reads `episodes: true` as 1 episode, `episodes: "2"` and `episodes: 2.0`
as 2, `radial_um: "5"` as 5, `hayati: "false"` as False and a `true` length as 1.0 m: typos
(or a quoted value) a user should hear about, not a run that means something else. Files
load with yaml_source.NumbersLoader, which reads `1.5e5` as a float (PyYAML alone left it a
string), so a number written the common way is still a number."""

from __future__ import annotations

import numbers
import types
import typing
from typing import Any

from pydantic import BaseModel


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
    for key, value in data.items():
        field = model.model_fields.get(key) if isinstance(key, str) else None
        if field is None:
            continue
        want = _bent(value, _kinds(field.annotation), _is_switch(field.annotation))
        if want is None and isinstance(value, list | tuple):
            item_kinds = _items(field.annotation)
            want = next((w for w in (_bent(v, item_kinds) for v in value) if w), None)
            if want is not None:
                raise ValueError(f"{key}: expected {want} in every item, got {list(value)!r}")
        if want is not None:
            raise ValueError(f"{key}: expected {want}, got {value!r}")
    return data
