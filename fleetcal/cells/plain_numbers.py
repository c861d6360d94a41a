"""Counts are whole numbers and switches are booleans, whatever pydantic's lax mode takes.

Why: lax validation reads `episodes: true` as 1 episode, `episodes: "2"` and `episodes: 2.0`
as 2, and a `true` length as 1.0 m: typos a user should hear about, not a run that means
something else. Floats still take numeric strings, because PyYAML reads `1.5e5` (no dot) as
a string and robot files written that way are common."""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel


def _kinds(annotation: Any) -> set[type]:
    """The plain types an annotation admits (int, float, bool, ...), unions unpacked."""
    origin = typing.get_origin(annotation)
    if origin is typing.Union or origin is types.UnionType:
        return set().union(*(_kinds(a) for a in typing.get_args(annotation)))
    if origin is typing.Annotated:
        return _kinds(typing.get_args(annotation)[0])
    return {annotation} if isinstance(annotation, type) else set()


def refuse_lax_numbers(model: type[BaseModel], data: Any) -> Any:
    """A `mode="before"` check: a bool where a number is expected, or a string or a float
    where a whole number is, raises naming the key."""
    if not isinstance(data, dict):
        return data
    for key, value in data.items():
        field = model.model_fields.get(key) if isinstance(key, str) else None
        if field is None:
            continue
        kinds = _kinds(field.annotation)
        if bool in kinds or not kinds & {int, float}:
            continue
        whole = int in kinds and float not in kinds
        if isinstance(value, bool) or (whole and not isinstance(value, int)):
            want = "an integer" if whole else "a number"
            raise ValueError(f"{key}: expected {want}, got {value!r}")
    return data
