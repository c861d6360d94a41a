"""Raw zenoh settings given by the user next to the ones fleetcal sets itself: the checks that
keep an override from undoing a setting the caller made on purpose (endpoints, auth, scouting).
No zenoh import, so a config can be checked without starting it."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

SCOUTING_OFF = ("scouting", "multicast", "enabled")
ADMIN_WRITE_OFF = ("adminspace", "permissions", "write")
#: paths whose ``false`` only tightens what fleetcal sets (or zenoh defaults to)
OFF_IS_SAFE = (SCOUTING_OFF, ADMIN_WRITE_OFF)
#: zenoh settings no fleetcal session takes from an override, whoever owns the rest: plugins
#: (the REST plugin alone opens an HTTP port on every interface) and remote writes to the
#: admin space (a peer could rewrite the session's config: endpoints, credentials)
NEVER_OVERRIDDEN = {
    "plugins": "loads zenoh plugins (one opens an HTTP port on every interface): fleetcal "
    "sessions load none",
    "plugins_loading": "loads zenoh plugins from disk: fleetcal sessions load none",
    "adminspace/permissions/write": "lets a peer rewrite this session's config (endpoints, "
    "credentials) through the admin space: only false is allowed; give nested keys as paths",
}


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
        if k in OFF_IS_SAFE and value is False:
            continue  # what fleetcal sets (or zenoh defaults to) anyway: off only tightens
        for path, owner in {**NEVER_OVERRIDDEN, **owned}.items():
            o = _path(path)
            if k[: len(o)] == o or o[: len(k)] == k:
                return str(key), owner
    return None
