"""Raw zenoh settings given by the user next to the ones fleetcal sets itself: the checks that
keep an override from undoing a setting the caller made on purpose (endpoints, auth, scouting).
No zenoh import, so a config can be checked without starting it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

SCOUTING_OFF = ("scouting", "multicast", "enabled")


def _path(key: str) -> tuple[str, ...]:
    return tuple(p for p in str(key).split("/") if p)  # zenoh ignores empty chunks


def override_conflict(
    overrides: Mapping[str, Any] | None, owned: Mapping[str, str]
) -> tuple[str, str] | None:
    """(override key, owner) of the first raw override that sets an ``owned`` key path or a
    parent of one (inserting a parent resets everything below it to zenoh's defaults: e.g.
    ``scouting: {...}`` turns multicast scouting back on); None when all are free."""
    for key, value in (overrides or {}).items():
        k = _path(key)
        if k == SCOUTING_OFF and value is False:
            continue  # what fleetcal sets anyway: turning it off again only tightens
        for path, owner in owned.items():
            o = _path(path)
            if k[: len(o)] == o or o[: len(k)] == k:
                return str(key), owner
    return None
