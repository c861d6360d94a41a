"""Robot-side telemetry agent: what a simulation (or a real cell controller) calls each iteration.

One agent serves the robots of one cell: it holds one liveliness token per robot, publishes
their telemetry (one sample per robot, or one per cell with ``batch=True`` for large fleets;
agents of several cells may share one ``transport``), and hands the caller each new command
once. Commands re-sent by the coordinator (same
``cmd_id``) are not handed out again; the agent re-acks them with the last status instead,
which is what makes re-sends and coordinator restarts safe.

When the coordinator is gone (its liveliness token ``<prefix>/coordinator`` vanished) nothing
changes for the robots: they keep producing with their last calibration, keep publishing (zenoh
routes the samples to nobody) and keep reporting the last command they acked, so a restarted
coordinator learns from the first records which calibrations finished meanwhile.
``coordinator_online`` and ``coordinator_outages`` tell the caller what happened.

Typical use in a runner::

    agent = RobotTelemetryAgent("tcp/127.0.0.1:7447", "site", "cell1", ["r1", "r2"])
    agent.publish([Telemetry(robot_id="r1", sim_time_s=t, seq=i, error_ewma_m=e, ...)])
    for cmd in agent.poll_commands():
        agent.ack(cmd, "accepted")      # then "done" when the calibration is finished
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace

from fleetcal.fleet import keys
from fleetcal.fleet.codec import (
    Ack,
    Command,
    Telemetry,
    decode_command,
    encode_ack,
    encode_batch,
    encode_telemetry,
)
from fleetcal.fleet.transport import DEFAULT_ENDPOINT, Transport, make_config
from fleetcal.fleet.zenoh_overrides import override_conflict

#: How long a telemetry sample may wait for room in the send queue before it is dropped. zenoh's
#: default (1 ms) drops samples whenever the robot's process is descheduled for a moment on a
#: busy host; 100 ms (one period at 10 Hz) drops only when the link is really congested.
WAIT_BEFORE_DROP_US = 100_000
#: Send-queue depth (64 KiB batches) for data priority: one cell agent process may emit a burst
#: of hundreds of batches per tick; zenoh's default of 2 makes them wait for the socket.
DATA_QUEUE_BATCHES = 16
#: Reconnection back-off to a restarted coordinator: zenoh's default grows to 4 s, which alone
#: exceeds a 3 s staleness limit; 100 ms doubling to 1 s finds it again within about a second.
RETRY_INIT_MS = 100
RETRY_MAX_MS = 1000
#: After this long with its own session connected to nobody, an agent warns once: wrong
#: credentials or certificates, or nothing listening (zenoh itself keeps retrying silently)
NO_ROUTE_WARN_S = 3.0
log = logging.getLogger(__name__)
#: zenoh settings a robot session's own arguments set: overrides may not undo them
_AGENT_OWNED = {
    path: f"set by {owner}, not by an override"
    for path, owner in {
        "mode": "mode",
        "listen/endpoints": "nothing (a robot session never listens)",
        "connect/endpoints": "connect",
        "transport/auth": "user and password",
        "scouting/multicast": "nothing (robots connect to the endpoints given, never scout)",
    }.items()
}


def agent_config(
    connect: Sequence[str],
    mode: str = "peer",
    user: str | None = None,
    password: str | None = None,
    overrides: dict | None = None,
):
    """zenoh config of a robot-side session: connect only, never listen. ``overrides`` adds
    raw zenoh settings (TLS certificates, for example), never endpoints, mode, credentials or
    multicast scouting."""
    clash = override_conflict(overrides, _AGENT_OWNED)
    if clash is not None:
        raise ValueError(f"zenoh override {clash[0]!r}: {clash[1]}")
    return make_config(
        mode=mode,
        listen=[],
        connect=connect,
        user=user,
        password=password,
        overrides={
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop": WAIT_BEFORE_DROP_US,
            "transport/link/tx/queue/size/data": DATA_QUEUE_BATCHES,
            "connect/retry": {
                "period_init_ms": RETRY_INIT_MS,
                "period_max_ms": RETRY_MAX_MS,
                "period_increase_factor": 2,
            },
            **(overrides or {}),
        },
    )


class CoordinatorPresence:
    """Whether a shard's coordinator is up, from its liveliness token: one watch per session,
    however many cells the session's agents serve."""

    def __init__(self, transport: Transport, prefix: str) -> None:
        self.online = False
        self.outages = 0  # times the token went away while watched
        transport.watch_liveliness(keys.coordinator_token(prefix), self._on_change)

    def _on_change(self, _key: str, alive: bool) -> None:
        if self.online and not alive:
            self.outages += 1
        self.online = alive


class RobotTelemetryAgent:
    def __init__(
        self,
        endpoint: str | Sequence[str] = DEFAULT_ENDPOINT,
        site: str = "site",
        cell: str = "cell",
        robot_ids: Sequence[str] = (),
        *,
        batch: bool = False,
        mode: str = "peer",
        user: str | None = None,
        password: str | None = None,
        transport: Transport | None = None,
        group: str | None = None,
        presence: CoordinatorPresence | None = None,
    ) -> None:
        keys.check_name(site, "site")
        #: the shard prefix of every key (``site`` or ``site/group``)
        self.site = site = keys.shard_prefix(site, group)
        self.cell = keys.check_name(cell, "cell")
        self.robot_ids = [keys.check_name(r, "robot") for r in robot_ids]
        self.batch = batch
        connect = [endpoint] if isinstance(endpoint, str) else list(endpoint)
        self._owns_transport = transport is None
        self.transport = transport or Transport(agent_config(connect, mode, user, password))
        self._connect = connect
        #: monotonic time of the one check for a route (None: checked, or not this agent's)
        self._route_check_at = time.monotonic() + NO_ROUTE_WARN_S if transport is None else None
        self._seq: dict[str, int] = dict.fromkeys(self.robot_ids, 0)
        self._inbox: deque[tuple[float, bytes]] = deque()
        #: wall-clock arrival of each command id's first delivery (for latency measurements)
        self.received_at: dict[str, float] = {}
        self._acked: dict[str, str | None] = {}  # cmd_id -> last status sent (None: handed out)
        #: robot -> (cmd_id, status) of the last ack it sent, reported in its telemetry
        self._last: dict[str, tuple[str, str]] = {}
        self._lock = threading.Lock()
        self.counters = {"published": 0, "commands": 0, "duplicates": 0, "bad_commands": 0}
        self._tokens = {r: self.transport.token(keys.liveliness(site, cell, r)) for r in robot_ids}
        if batch:
            self._batch_put = self.transport.publisher(keys.cell_telemetry(site, cell))
        else:
            self._puts = {
                r: self.transport.publisher(keys.telemetry(site, cell, r)) for r in robot_ids
            }
        inbox = self._inbox

        def on_cmd(_key: str, payload: bytes) -> None:
            inbox.append((time.time(), payload))

        # a batching cell gateway listens to its cell's commands; a robot with its own
        # credential only to its own key, which is all its access-control rules allow
        for key in (
            [keys.cell_cmds(site, cell)] if batch else [keys.cmd(site, cell, r) for r in robot_ids]
        ):
            self.transport.subscribe(key, on_cmd)
        #: the coordinator's presence (agents of several cells on one session may share one)
        self.presence = presence or CoordinatorPresence(self.transport, site)

    @property
    def coordinator_online(self) -> bool:
        return self.presence.online

    @property
    def coordinator_outages(self) -> int:
        return self.presence.outages

    # ---------------------------------------------------------------- telemetry
    def _complete(self, rec: Telemetry | Mapping, now: float) -> Telemetry:
        if isinstance(rec, Mapping):
            d = dict(rec)
            if "seq" not in d:
                d["seq"] = self._seq.get(d["robot_id"], 0)
            rec = Telemetry(**d)
        if rec.robot_id not in self._seq:
            raise ValueError(f"robot {rec.robot_id!r} is not served by this agent")
        self._seq[rec.robot_id] = max(self._seq[rec.robot_id], rec.seq + 1)
        last = self._last.get(rec.robot_id, ("", ""))
        if rec.cell == self.cell and rec.sent_at and (rec.last_cmd_id, rec.last_cmd_status) == last:
            return rec
        return replace(
            rec,
            cell=self.cell,
            sent_at=rec.sent_at or now,
            last_cmd_id=last[0],
            last_cmd_status=last[1],
        )

    def publish(self, records: Iterable[Telemetry | Mapping]) -> int:
        """Publish this iteration's records (seq filled in from a per-robot counter when a
        mapping omits it); return how many were sent."""
        now = time.time()
        recs = [self._complete(r, now) for r in records]
        if not recs:
            return 0
        if self.batch:
            self._batch_put(encode_batch(self.cell, recs))
        else:
            for r in recs:
                self._puts[r.robot_id](encode_telemetry(r))
        self.counters["published"] += len(recs)
        if self._route_check_at is not None and time.monotonic() >= self._route_check_at:
            self._route_check_at = None
            self._warn_if_unconnected()
        return len(recs)

    def _warn_if_unconnected(self) -> None:
        """One warning when this agent's session reached no peer or router at all: its records
        go nowhere, yet nothing fails (a refused handshake looks like an absent listener). A
        session that did reach the coordinator, which has since gone away, is not that case:
        its outage is counted (presence.outages) and its commands are re-sent on return."""
        if self.transport.peers() or self.presence.online or self.presence.outages:
            return
        self.counters["no_route_warnings"] = 1
        log.warning(
            "telemetry agent for %s/%s: no session reached at %s after %.0f s (wrong "
            "user/password or certificate, or nothing listening): its records go nowhere",
            self.site,
            self.cell,
            ", ".join(self._connect),
            NO_ROUTE_WARN_S,
        )

    # ---------------------------------------------------------------- commands
    def poll_commands(self) -> list[Command]:
        """New commands for this agent's robots, each returned once."""
        out = []
        while self._inbox:
            t_recv, raw = self._inbox.popleft()
            try:
                cmd = decode_command(raw)
            except Exception:  # CodecError, or anything a hostile payload may still provoke:
                self.counters["bad_commands"] += 1  # the robot's control loop never dies here
                continue
            if cmd.robot_id not in self._seq or cmd.cell != self.cell:
                continue
            with self._lock:
                seen = cmd.cmd_id in self._acked
                last = self._acked.get(cmd.cmd_id)
                if not seen:
                    self._acked[cmd.cmd_id] = None
            if seen:
                self.counters["duplicates"] += 1
                if last is not None:
                    self._send_ack(cmd, last)
                continue
            self.counters["commands"] += 1
            self.received_at[cmd.cmd_id] = t_recv
            out.append(cmd)
        return out

    def ack(self, cmd: Command, status: str = "accepted") -> None:
        """Acknowledge ``cmd``: accepted (starting), done (finished) or rejected (refused)."""
        with self._lock:
            self._acked[cmd.cmd_id] = status
            self._last[cmd.robot_id] = (cmd.cmd_id, status)
        self._send_ack(cmd, status)

    def _send_ack(self, cmd: Command, status: str) -> None:
        ack = Ack(cmd_id=cmd.cmd_id, robot_id=cmd.robot_id, status=status, sent_at=time.time())
        self.transport.put(
            keys.ack(self.site, self.cell, cmd.robot_id), encode_ack(ack), command=True
        )

    # ---------------------------------------------------------------- lifecycle
    def drop_robot(self, robot_id: str) -> None:
        """Withdraw one robot's liveliness token (it left the fleet or died)."""
        tok = self._tokens.pop(robot_id, None)
        if tok is not None:
            self.transport.drop_token(tok)

    def last_command(self, robot_id: str) -> tuple[str, str]:
        """(cmd_id, status) of the last ack ``robot_id`` sent: what its telemetry reports."""
        return self._last.get(robot_id, ("", ""))

    def close(self) -> None:
        """Close the session (if this agent opened it) or withdraw this cell's tokens."""
        if self._owns_transport:
            self.transport.close()
        else:
            for r in list(self._tokens):
                self.drop_robot(r)

    def __enter__(self) -> RobotTelemetryAgent:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
