"""Zenoh key expressions of the fleet contract (DESIGN.md "Fleet contracts"), as pure strings.

Kept apart from transport.py so the codec, agent, daemon and tests agree on one spelling
without importing zenoh. Every key starts with a shard prefix: the site (``site1``), or the site
and a cell group (``site1/g1``) when a site's cells are split between coordinators; a shard's
subscriptions match its own prefix only, so no key of one shard reaches another.
"""

from __future__ import annotations

import re

ROOT = "fleetcal"
#: Names a cell or robot may not take, because they are chunks of other keys.
RESERVED = frozenset({"coordinator", "telemetry", "cmd", "ack", "status"})
_NAME = re.compile(r"^[A-Za-z0-9_\-.]{1,64}$")


_seen_valid: set[str] = set()  # names repeat at every record: remember the good ones


def valid_name(name: object) -> bool:
    """A site, cell or robot id is one plain key chunk: no '/', '*', '$', '?', '#', '@'."""
    if type(name) is not str:
        return False
    if name in _seen_valid:
        return True
    # only dots ('.', '..'): path steps wherever an id names a folder or a URL part
    ok = bool(_NAME.match(name)) and name not in RESERVED and name.strip(".") != ""
    if ok and len(_seen_valid) < 1_000_000:
        _seen_valid.add(name)
    return ok


def check_name(name: str, what: str) -> str:
    if not valid_name(name):
        raise ValueError(
            f"invalid {what} name {name!r}: use 1-64 of [A-Za-z0-9_-.], not only dots, not reserved"
        )
    return name


def split_prefix(prefix: str) -> tuple[str, str | None]:
    """``site`` or ``site/group`` (a shard's prefix, as `--site` takes it): site and group."""
    site, _, group = prefix.partition("/")
    return site, group or None


def shard_prefix(site: str, group: str | None = None) -> str:
    """``site`` or ``site/group``: the chunks every key of one coordinator's shard starts with."""
    check_name(site, "site")
    return site if group is None else f"{site}/{check_name(group, 'group')}"


def telemetry(site: str, cell: str, robot: str) -> str:
    return f"{ROOT}/{site}/{cell}/{robot}/telemetry"


def cell_telemetry(site: str, cell: str) -> str:
    """Per-cell batch telemetry (one sample carries many robots' records)."""
    return f"{ROOT}/{site}/{cell}/telemetry"


def cmd(site: str, cell: str, robot: str) -> str:
    return f"{ROOT}/{site}/{cell}/{robot}/cmd"


def ack(site: str, cell: str, robot: str) -> str:
    return f"{ROOT}/{site}/{cell}/{robot}/ack"


def liveliness(site: str, cell: str, robot: str) -> str:
    return f"{ROOT}/{site}/{cell}/{robot}"


def status(site: str) -> str:
    return f"{ROOT}/{site}/coordinator/status"


#: the fleet-wide query: every shard's coordinator answers it on its own status key
ALL_STATUS = f"{ROOT}/**/coordinator/status"


def coordinator_token(site: str) -> str:
    """Liveliness token a running coordinator holds, so its robots see when it is gone."""
    return f"{ROOT}/{site}/coordinator"


# Subscription patterns used by the coordinator. ``site`` in every function is a shard prefix.
def all_robot_telemetry(site: str) -> str:
    return f"{ROOT}/{site}/*/*/telemetry"


def all_cell_telemetry(site: str) -> str:
    return f"{ROOT}/{site}/*/telemetry"


def all_acks(site: str) -> str:
    return f"{ROOT}/{site}/*/*/ack"


def all_liveliness(site: str) -> str:
    return f"{ROOT}/{site}/*/*"


def cell_cmds(site: str, cell: str) -> str:
    return f"{ROOT}/{site}/{cell}/*/cmd"


def parse(key: str, prefix: str | None = None) -> tuple[str, ...]:
    """Split a key into its chunks after the root: ('site', 'cell', 'robot', 'telemetry'); with
    ``prefix`` the chunks after it (() when the key is not under that shard prefix)."""
    parts = key.split("/")
    if len(parts) < 2 or parts[0] != ROOT:
        return ()
    if prefix is None:
        return tuple(parts[1:])
    head = prefix.split("/")
    n = len(head)
    return tuple(parts[1 + n :]) if parts[1 : 1 + n] == head else ()
