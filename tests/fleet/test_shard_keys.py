"""Shard prefixes keep shards' keys apart, and the fleet table reports what the shards said."""

from __future__ import annotations

import pytest

from fleetcal.fleet import keys
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.shard_status import fleet_table, shard_summary


def test_prefix_and_parse():
    assert keys.shard_prefix("plant") == "plant"
    assert keys.shard_prefix("plant", "g1") == "plant/g1"
    key = keys.telemetry(keys.shard_prefix("plant", "g1"), "c1", "r1")
    assert key == "fleetcal/plant/g1/c1/r1/telemetry"
    assert keys.parse(key, "plant/g1") == ("c1", "r1", "telemetry")
    assert keys.parse(key, "plant/g2") == ()  # another shard's key
    assert keys.parse("fleetcal/plant/c1/r1/telemetry", "plant/g1") == ()
    with pytest.raises(ValueError, match="group"):
        keys.shard_prefix("plant", "a/b")
    with pytest.raises(ValueError, match="group"):
        keys.shard_prefix("plant", "coordinator")


def test_config_group():
    assert CoordinatorConfig(site="plant").prefix == "plant"
    assert CoordinatorConfig(site="plant", group="g1").prefix == "plant/g1"
    with pytest.raises(ValueError, match="group"):
        CoordinatorConfig(site="plant", group="g/1")


def _summary(prefix: str, zid: str, robots: int, online: int) -> dict:
    class T:
        pass

    t = T()
    t.zid = zid
    site, _, group = prefix.partition("/")
    st = {
        "site": site,
        "group": group or None,
        "prefix": prefix,
        "t": 100.0,
        "robots_total": robots,
        "gauges": {"robots_online": online, "robots_calibrating": 1, "requests_pending": 2},
        "counters": {"records_ingested": 7},
        "last_decision": {"t": 98.0, "kind": "issue", "robot": "r1", "reason": "limit"},
    }
    return shard_summary(st, t)


def test_table_lines_totals_and_duplicates():
    rows = [_summary("plant/g1", "a", 6, 5), _summary("plant/g2", "b", 4, 4)]
    assert rows[0]["stale"] == 1
    text = fleet_table(rows, now=100.0).splitlines()
    assert text[0].split() == [
        "shard", "robots", "online", "stale", "calibrating", "queue", "last", "decision"
    ]  # fmt: skip
    assert text[1].split()[:6] == ["plant/g1", "6", "5", "1", "1", "2"]
    assert "issue r1 (limit) 2.0 s ago" in text[1]
    assert text[3].split()[:8] == ["total", "(2", "shards)", "10", "9", "1", "2", "4"]
    assert "warning" not in "\n".join(text)
    dup = fleet_table([*rows, _summary("plant/g1", "c", 6, 6)], now=100.0)
    assert dup.splitlines()[-1].startswith("warning: shard(s) plant/g1 answered by more than one")
    assert "total (2 shards, 3 coordinators)" in dup  # two shards, whatever answers them


def test_names_of_only_dots_are_refused():
    from fleetcal.fleet.keys import check_name, valid_name

    assert not valid_name(".") and not valid_name("..") and not valid_name("...")
    assert valid_name("r.1") and valid_name(".r1") and valid_name("a..b")
    with pytest.raises(ValueError, match="not only dots"):
        check_name("..", "robot")
