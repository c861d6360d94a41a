"""A zenoh router for a sharded fleet: robots and coordinators of a site connect to it, routers
connect to each other, and zenoh's own routing carries every key between them.

Nothing fleetcal-specific runs in it: it is a plain zenoh session in router mode, opened through
the transport module, with multicast scouting off, listen endpoints pinned and a session limit
sized for a fleet (zenoh's default of 1,000 is below one site of per-robot sessions).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from collections.abc import Sequence

from fleetcal.fleet.agent import DATA_QUEUE_BATCHES, NO_ROUTE_WARN_S, WAIT_BEFORE_DROP_US
from fleetcal.fleet.transport import Transport, make_config

#: ``transport/unicast/max_sessions``: zenoh's default is 1,000
MAX_SESSIONS = 10_000


def router_config(listen: Sequence[str], connect: Sequence[str], max_sessions: int = MAX_SESSIONS):
    """The zenoh config of one fleet router."""
    if max_sessions < 1:
        raise ValueError("max_sessions must be at least 1")
    return make_config(
        mode="router",
        listen=listen,
        connect=connect,
        overrides={
            "transport/unicast/max_sessions": int(max_sessions),
            # forwarding to a busy coordinator: wait and queue as the robots' own sessions do
            # (zenoh's 1 ms wait drops telemetry whenever the coordinator is descheduled)
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop": (
                WAIT_BEFORE_DROP_US
            ),
            "transport/link/tx/queue/size/data": DATA_QUEUE_BATCHES,
            # a router started before its peer keeps trying, quickly, instead of giving up
            "connect/retry": {"period_init_ms": 100, "period_max_ms": 1000},
        },
    )


def _log(msg: str, level: str = "info", **fields: object) -> None:
    """One JSON line, keyed as the coordinator's (t, level, msg), so one parser reads both."""
    line = {"t": round(time.time(), 3), "level": level, "msg": msg, **fields}
    print(json.dumps(line), file=sys.stderr)


def serve_router(
    listen: Sequence[str], connect: Sequence[str], max_sessions: int = MAX_SESSIONS
) -> int:
    """Run a router until SIGINT or SIGTERM; return the exit code."""
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        _log("signal received, stopping", signal=signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    with Transport(router_config(listen, connect, max_sessions)) as t:
        _log(
            "router started",
            zid=t.zid,
            listen=list(listen),
            connect=list(connect),
            max_sessions=max_sessions,
        )
        check_at = time.monotonic() + NO_ROUTE_WARN_S if connect else None
        while not stop.wait(0.2):  # a short wait keeps signals prompt
            if check_at is not None and time.monotonic() >= check_at:
                check_at = None
                if not t.peers():  # a mistyped --connect: the rest of the mesh never hears it
                    _log(
                        f"no session reached at {', '.join(connect)} after "
                        f"{NO_ROUTE_WARN_S:.0f} s (nothing listening, or its handshake "
                        "refused); still trying",
                        level="warning",
                        connect=list(connect),
                    )
    _log("router stopped")
    return 0
