"""The fleet-wide view of a sharded fleet: each coordinator's one-line summary, gathered by one
query on ``fleetcal/**/coordinator/status?robots=0`` and printed as a table.

A shard answers on its own concrete key, so the replies say which shard is which; the summary
carries no robot rows, so a fleet of many shards answers in a few hundred bytes each.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from typing import Any

from fleetcal.fleet import keys

SCHEMA = "fleetcal.shard-summary/1"
FLEET_QUERY = f"{keys.ALL_STATUS}?robots=0"
COLUMNS = ("shard", "robots", "online", "stale", "calibrating", "queue", "last decision")


def shard_summary(st: dict[str, Any], transport: Any) -> dict[str, Any]:
    """One shard's line, from the coordinator's status snapshot ``st``."""
    g = st.get("gauges", {})
    total = int(st.get("robots_total", len(st.get("robots", {}))))
    online = int(g.get("robots_online", 0))
    return {
        "schema": SCHEMA,
        "site": st.get("site"),
        "group": st.get("group"),
        "prefix": st.get("prefix"),
        "zid": transport.zid if transport is not None else None,
        "t": st.get("t"),
        "robots": total,
        "online": online,
        "stale": total - online,  # known robots that are silent or whose token is gone
        "calibrating": int(g.get("robots_calibrating", 0)),
        "queue": int(g.get("requests_pending", 0)),
        "inflight": int(g.get("commands_inflight", 0)),
        "records_ingested": int(st.get("counters", {}).get("records_ingested", 0)),
        "last_decision": st.get("last_decision"),
    }


def gather(transport: Any, timeout_s: float = 3.0) -> list[dict[str, Any]]:
    """Every shard's summary that answers within ``timeout_s``, sorted by prefix."""
    out = []
    for key, payload in transport.replies(FLEET_QUERY, timeout_s):
        try:
            row = json.loads(payload)
        except ValueError:
            continue
        if isinstance(row, dict) and row.get("schema") == SCHEMA:
            row["key"] = key
            out.append(row)
    return sorted(out, key=lambda r: (str(r.get("prefix")), str(r.get("zid"))))


def _decision(d: dict | None, now: float) -> str:
    if not d:
        return "-"
    return f"{d.get('kind')} {d.get('robot')} ({d.get('reason')}) {now - float(d['t']):.1f} s ago"


def fleet_table(rows: list[dict[str, Any]], now: float | None = None) -> str:
    """Fixed-width text table, one line per shard, a total line, and a warning line for a
    shard prefix answered by two coordinators (two configs claiming the same cells)."""
    now = time.time() if now is None else now
    lines = [
        [
            str(r.get("prefix")),
            str(r["robots"]),
            str(r["online"]),
            str(r["stale"]),
            str(r["calibrating"]),
            str(r["queue"]),
            _decision(r.get("last_decision"), now),
        ]
        for r in rows
    ]
    shards = len({str(r.get("prefix")) for r in rows})
    label = f"total ({shards} shard{'' if shards == 1 else 's'}"
    label += f", {len(rows)} coordinators)" if shards != len(rows) else ")"
    tot = [
        label,
        *(str(sum(int(r[c]) for r in rows)) for c in COLUMNS[1:6]),
        "",
    ]
    table = [list(COLUMNS), *lines, tot]
    width = [max(len(row[i]) for row in table) for i in range(len(COLUMNS))]
    text = [
        "  ".join(c.ljust(w) for c, w in zip(row, width, strict=True)).rstrip() for row in table
    ]
    dup = [p for p, n in Counter(str(r.get("prefix")) for r in rows).items() if n > 1]
    if dup:
        text.append(
            f"warning: shard(s) {', '.join(dup)} answered by more than one coordinator (the "
            "total counts each coordinator's robots)"
        )
    return "\n".join(text)


RETRY_S = 0.25  # between asks while nothing answers


class FleetUnreachableError(RuntimeError):
    """No session could be opened to the given endpoints, or nothing answered."""


def _open_failure(exc: Exception, timeout_s: float) -> str:
    """Why a client session did not open, in the user's terms: zenoh's "Unable to connect
    to any of [Single(...)]. Timeout!" means nothing accepted the connection in time."""
    text = " ".join(str(exc).split(" at /", 1)[0].split())  # not zenoh's source path
    if text.startswith("Unable to connect to any of"):
        return (
            f"nothing accepted a connection within {timeout_s:g} s (is a router or "
            "coordinator listening there, and is the port right?)"
        )
    return text[:160]


def query_fleet(connect: list[str], timeout_s: float = 3.0) -> list[dict[str, Any]]:
    """Open a client session to ``connect`` (a router or a coordinator), gather, close."""
    from fleetcal.fleet.transport import Transport, make_config

    cfg = make_config(
        mode="client", connect=connect, overrides={"connect/timeout_ms": int(timeout_s * 1000)}
    )
    try:
        transport = Transport(cfg)
    except Exception as exc:  # zenoh's ZError: nothing listens there
        raise FleetUnreachableError(
            f"cannot reach {', '.join(connect)}: {_open_failure(exc, timeout_s)}"
        ) from None
    end = time.monotonic() + timeout_s
    with transport:  # a query no queryable matches returns at once: ask again until the end
        rows = gather(transport, timeout_s)
        while not rows and time.monotonic() < end - RETRY_S:
            time.sleep(RETRY_S)  # a coordinator still starting answers a later ask
            rows = gather(transport, max(end - time.monotonic(), RETRY_S))
    if not rows:
        raise FleetUnreachableError(
            f"no coordinator answered {FLEET_QUERY} within {timeout_s:g} s via {', '.join(connect)}"
        )
    return rows
