"""The coordinator daemon: a thin shell that moves bytes between zenoh and :class:`FleetCore`.

Zenoh callbacks only enqueue; one loop thread decodes, updates the core, runs the watchdog and
publishes the journaled commands, so the core needs no locks. Status (zenoh queryable and HTTP)
is served from a snapshot the loop refreshes. SIGINT/SIGTERM stop the loop, snapshot the journal
and close the session. Logs are JSON lines on stderr.
"""

from __future__ import annotations

import contextlib
import faulthandler
import json
import logging
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable

from fleetcal.fleet import keys
from fleetcal.fleet.agent import NO_ROUTE_WARN_S
from fleetcal.fleet.codec import (
    CodecError,
    decode_ack,
    decode_batch,
    decode_telemetry,
    encode_command,
)
from fleetcal.fleet.config import CoordinatorConfig, open_to_others
from fleetcal.fleet.core import FleetCore
from fleetcal.fleet.http_status import StatusServer
from fleetcal.fleet.metrics import CoordinatorMetrics
from fleetcal.fleet.rejections import ReportLimiter, clip
from fleetcal.fleet.shard_status import gather, shard_summary
from fleetcal.fleet.status_page import RefusedPageError, parse_page
from fleetcal.fleet.store import Journal, JournalError, journal_files
from fleetcal.fleet.transport import Transport, make_config
from fleetcal.fleet.trends import Trends
from fleetcal.fleet.waits import waiting

MAX_QUEUE = 200_000
CHANNEL_CAPACITY = 65_536
MAX_BATCH_ITEMS = 20_000
STATUS_PERIOD_S = 0.5
WATCHDOG_PERIOD_S = 0.1
#: robots per status page (zenoh queryable ``?offset=N;limit=M``, HTTP ``?offset=N&limit=M``)
STATUS_PAGE = 500
FLEET_PERIOD_S = 5.0  # the dashboard's shard table refresh
FLEET_TIMEOUT_S = 2.0
LIVE_AFTER_S = 10.0  # /healthz fails when the loop has not turned for this long
READY_AFTER_S = 2.0  # /readyz fails sooner: a stalled loop should get no new work
#: chunks after the shard prefix and the literal last chunk of each input's key
_KEY_SHAPE = {
    "tel": (2, "telemetry"),
    "batch": (1, "telemetry"),
    "ack": (2, "ack"),
    "live": (2, None),
}


def _last_liveliness(items: list[tuple[str, str, bytes]]) -> int:
    """The index of the batch's last liveliness change (-1: none)."""
    return max((i for i, item in enumerate(items) if item[0] == "live"), default=-1)


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out = {
            "t": round(record.created, 3),
            "level": record.levelname.lower(),
            "msg": record.getMessage(),
        }
        out.update(getattr(record, "fields", {}))
        return json.dumps(out, default=str)


def json_logger(name: str = "fleetcal.coordinator", level: int = logging.INFO) -> logging.Logger:
    log = logging.getLogger(name)
    if not log.handlers:
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(JsonFormatter())
        log.addHandler(h)
        log.propagate = False
    log.setLevel(level)
    return log


def _drain(
    tag: str, poll: Callable[[], tuple[str, bytes] | None], items: list[tuple[str, str, bytes]]
) -> int:
    """Append up to MAX_BATCH_ITEMS of one input's samples to ``items``; return how many (the
    cap bounds a turn, so one flooded input cannot stall the rest)."""
    n = 0
    while n < MAX_BATCH_ITEMS:
        got = poll()
        if got is None:
            break
        items.append((tag, got[0], got[1]))
        n += 1
    return n


class Coordinator:
    def __init__(self, cfg: CoordinatorConfig, log: logging.Logger | None = None) -> None:
        self.cfg = cfg
        self.log = log or json_logger()
        self.stop_event = threading.Event()
        self._q: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()
        self.journal = Journal(cfg.db, fsync=cfg.fsync)
        try:
            self.journal.claim(cfg.prefix)
        except JournalError:  # another site's journal: left as it was, and its lock let go
            self.journal.close()
            raise
        self.core = FleetCore(cfg, self.journal)
        self.transport: Transport | None = None
        self.http: StatusServer | None = None
        self._polls: list[tuple[str, Callable[[], tuple[str, bytes] | None]]] = []
        self._status_json = b"{}"
        self._summary_json = b"{}"
        self._fleet: dict = {"t": None, "shards": []}  # every shard's summary, for /fleet.json
        self._status: dict = {}
        self._rows: list[tuple[str, dict]] = []
        self._metrics = ""
        self._gauges: dict[str, float] = {}
        self.metrics = CoordinatorMetrics(
            self._metric_counters,
            lambda: self._gauges,
            lambda: (
                (r, v.cell, v.error_m if v.reported else None, v.online)
                for r, v in self.core.views.items()
            ),
            limit_m=cfg.triggers.limit_mm * 1e-3,
        )
        self.core.on_decision_latency = self.metrics.observe_latency
        self.trends = Trends()
        self._last_watchdog = self._last_compact = self._last_status = time.time()
        self._side_limiter = ReportLimiter(cfg.log_interval_s)
        self._beat = time.monotonic()  # last loop iteration, for /healthz and /readyz
        self._ready = False
        self._backlog = 0  # items drained at the last turn from inputs it left unemptied
        self._drained = 0  # items the loop's last turn drained

    def _emit(self, msg: str, level: int = logging.INFO, **fields: object) -> None:
        self.log.log(level, msg, extra={"fields": fields})

    # ---------------------------------------------------------------- setup
    def start(self) -> None:
        cfg, site = self.cfg, self.cfg.prefix
        replayed = self.core.restore(time.time())
        a = cfg.auth
        zcfg = make_config(
            mode="router" if cfg.router else "peer",
            listen=cfg.listen,
            connect=cfg.connect,
            user=a.user,
            password=a.password,
            dictionary_file=a.dictionary_file,
            access_control=cfg.access_policy(),
            tls=cfg.tls.zenoh_keys() if cfg.tls else None,
            overrides=cfg.zenoh,
        )
        self.transport = t = Transport(zcfg)
        # high-rate streams go through zenoh-side FIFOs polled by the loop (no GIL per sample)
        self._polls = [
            ("ack", t.channel(keys.all_acks(site), 4096)),
            ("tel", t.channel(keys.all_robot_telemetry(site), CHANNEL_CAPACITY)),
            ("batch", t.channel(keys.all_cell_telemetry(site), CHANNEL_CAPACITY)),
        ]
        t.watch_liveliness(
            keys.all_liveliness(site),
            lambda k, alive: self._enqueue("live", k, b"1" if alive else b""),
        )
        t.queryable(keys.status(site), self._status_query)
        t.token(keys.coordinator_token(site))  # robots watch it: their coordinator is up
        t.queryable(f"{keys.ROOT}/{site}/coordinator/control", self._control)
        if cfg.http_port:
            self.http = StatusServer(
                cfg.http_port,
                lambda: self._status,
                lambda: self._metrics,
                self.health,
                lambda: self.trends.snapshot,
                lambda: self._fleet,
                self._status_query,
            )
            if self._side("http", self.http.start) is False:
                self.http = None
            else:  # the dashboard's shard table: only worth a query when someone may look
                threading.Thread(target=self._watch_fleet, name="fleet", daemon=True).start()
        self._side("status", self._refresh, time.time())
        self._ready = True
        if not cfg.authenticated:
            self._emit(
                "UNAUTHENTICATED MODE: any local process can publish as any robot and order "
                "recalibrations; for development on 127.0.0.1 only (see docs/fleet.md, "
                "'Threat model')",
                logging.WARNING,
                listen=cfg.listen,
            )
        exposed = open_to_others(cfg.auth.dictionary_file)
        if exposed is not None:
            self._emit(
                f"credentials file {cfg.auth.dictionary_file} is readable by other users "
                f"(mode {exposed:o}): every robot's password is in it; chmod 600 it",
                logging.WARNING,
            )
        self._emit(
            "coordinator started",
            site=cfg.site,
            group=cfg.group,
            listen=cfg.listen,
            mode="router" if cfg.router else "peer",
            db=cfg.db,
            replayed=replayed,
            http_port=self.http.port if self.http else None,
            cusum_h=round(self.core.limits.h, 3),
            ewma_L=round(self.core.limits.L, 3),
            arl0=self.core.limits.arl0,
        )

    def _watch_fleet(self) -> None:
        """Every FLEET_PERIOD_S, gather every shard's summary (one query, a few hundred bytes
        per shard) for ``/fleet.json``; off the loop thread, so a slow shard never stalls it."""
        while not self.stop_event.wait(FLEET_PERIOD_S if self._fleet["shards"] else 0.5):
            try:
                rows = gather(self.transport, FLEET_TIMEOUT_S)
            except Exception as exc:  # the session closing at shutdown, or zenoh refusing
                if self.stop_event.is_set():
                    return
                self.core.counters["side_errors_fleet"] += 1
                self._side_report("fleet", exc)
                continue
            self._fleet = {"t": time.time(), "shards": rows}

    def health(self) -> dict:
        """Liveness: the loop turned within LIVE_AFTER_S. Readiness: started and not stalled."""
        age = time.monotonic() - self._beat
        live = age < LIVE_AFTER_S and not self.stop_event.is_set()
        return {
            "live": live,
            "ready": live and self._ready and age < READY_AFTER_S,
            "loop_age_s": round(age, 3),
            "started": self._ready,
        }

    def _metric_counters(self) -> dict[str, float]:
        out: dict[str, float] = dict(self.core.counters)
        if self.http is not None:
            srv = self.http.server
            out.update(http_refused=srv.refused, http_reaped=srv.reaped, http_errors=srv.errors)
        return out

    def _enqueue(self, tag: str, key: str, payload: bytes) -> None:
        if self._q.qsize() >= MAX_QUEUE:
            self.core.counters["rejected_overload"] += 1
            return
        self.core.counters[f"queued_{tag}"] += 1
        self._q.put((tag, key, payload))

    def _status_query(self, params: str) -> bytes:
        """The snapshot, a page of it or the shard's summary (status_page.parse_page)."""
        try:
            asked = parse_page(params, STATUS_PAGE)
        except RefusedPageError as why:
            return json.dumps({"ok": False, "error": clip(str(why))}).encode()
        if asked == "summary":
            return self._summary_json
        if asked is None:
            return self._status_json
        off, lim = asked
        st, rows = self._status, self._rows
        page = {**st, "robots": dict(rows[off : off + lim]), "page": {"offset": off, "limit": lim}}
        return json.dumps(page).encode()

    def _control(self, params: str) -> bytes:
        """``.../coordinator/control?action=abort;robot=r1``: queue an operator order. A
        repeated parameter is refused: acting on one of two robots named is a guess."""
        pairs = [p.split("=", 1) for p in params.split(";") if "=" in p]
        kv = dict(pairs)
        if len(kv) != len(pairs):
            names = sorted({k for k, _ in pairs if [x for x, _ in pairs].count(k) > 1})
            why = f"repeated parameter(s) {', '.join(names)}: one order names one robot once"
            return json.dumps({"ok": False, "error": clip(why)}).encode()
        unknown = sorted(set(kv) - {"action", "robot"})
        if unknown:  # a typo'd or invented parameter: the order may not mean what was sent
            why = f"unknown parameter(s) {', '.join(unknown)}: an order takes action and robot"
            return json.dumps({"ok": False, "error": clip(why)}).encode()
        action, robot = kv.get("action"), kv.get("robot")
        if action not in ("abort", "resume") or not keys.valid_name(robot):
            return json.dumps({"ok": False, "error": "need action=abort|resume;robot=ID"}).encode()
        v = self.core.views.get(robot)  # a dict read from the zenoh thread: atomic
        if v is None:
            return json.dumps({"ok": False, "error": f"unknown robot: {robot}"}).encode()
        self._enqueue("order", robot or "", (action or "").encode())
        out: dict = {"ok": True, "queued": {"action": action, "robot": robot}}
        if not v.online:  # the scheduler holds it: nobody would receive it now
            out["held"] = "robot offline: sent when it is back"
        return json.dumps(out).encode()

    # ---------------------------------------------------------------- loop
    def _key_parts(self, tag: str, key: str) -> tuple[str, ...] | None:
        """(cell[, robot]) of a fleet key of the right shape under this shard's prefix, else
        None: wildcard keys (``**``), other shards and reserved or overlong chunks all reach
        the subscriptions."""
        n, last = _KEY_SHAPE[tag]
        parts = keys.parse(key, self.cfg.prefix)
        if len(parts) != n + (last is not None):
            return None
        if last is not None and parts[-1] != last:
            return None
        names = parts[:n]
        return names if all(keys.valid_name(x) for x in names) else None

    def _handle(self, tag: str, key: str, payload: bytes, now: float) -> bool:
        """Process one queued item; True if the scheduler may have something new to decide."""
        core = self.core
        if tag in _KEY_SHAPE:
            names = self._key_parts(tag, key)
            if names is None:
                if tag != "live":  # tokens of other shapes are simply not robots
                    core.reject("key", key=key, detail=tag, now=now)
                return False
        if tag == "tel":
            try:
                rec = decode_telemetry(payload, names[0], names[1])
            except CodecError as exc:
                core.reject(exc.reason, key=key, detail=str(exc), now=now)
                return False
            return core.ingest_many([rec], now)
        if tag == "batch":
            try:
                res = decode_batch(payload, names[0])
            except CodecError as exc:
                core.reject(exc.reason, key=key, detail=str(exc), now=now)
                return False
            for reason, n in res.rejected.items():
                core.reject(reason, n, key=key, detail="record inside a batch", now=now)
            return core.ingest_many(res.records, now)
        if tag == "ack":
            try:
                ack = decode_ack(payload, names[1])
            except CodecError as exc:
                core.reject(f"ack_{exc.reason}", key=key, detail=str(exc), now=now)
                return False
            core.on_ack(ack, now, cell=names[0])
            return True
        if tag == "live":
            core.on_liveliness(names[1], bool(payload), now, cell=names[0])
            return True
        if tag == "order":
            core.order(key, payload.decode(), now)
            return True
        return False

    def _collect(self, timeout_s: float) -> list[tuple[str, str, bytes]]:
        """Drain up to MAX_BATCH_ITEMS per input. An input still holding items at the cap is
        behind: what was taken from it counts in ``queue_depth`` (zenoh's FIFOs cannot be
        counted), while an input emptied this turn left nothing waiting."""
        items: list[tuple[str, str, bytes]] = []
        behind = 0
        for tag, poll in self._polls:  # acks first: they free slots
            n = _drain(tag, poll, items)
            if n >= MAX_BATCH_ITEMS:
                behind += n
        try:  # never block in SimpleQueue.get: a plain sleep stays responsive to signals
            for _ in range(MAX_BATCH_ITEMS):
                items.append(self._q.get_nowait())
        except queue.Empty:
            pass
        self._backlog, self._drained = behind, len(items)
        if not items:
            time.sleep(timeout_s)
        return items

    def step(self, timeout_s: float = 0.002) -> None:
        """One loop iteration: drain the inputs, decide, publish, housekeeping."""
        self._beat = time.monotonic()
        items = self._collect(timeout_s)
        now = time.time()
        last_live = _last_liveliness(items)
        for i, (tag, key, payload) in enumerate(items):
            try:
                if self._handle(tag, key, payload, now) and i >= last_live:
                    # decide at once rather than after the rest of a large batch; but the
                    # batch's liveliness changes land first, so a slot is never given to a
                    # robot whose own going offline is a later item of the same batch
                    self._publish(self.core.tick(time.time()))
            except Exception as exc:  # one bad sample must never stop the fleet's coordinator
                self.core.counters["internal_errors"] += 1
                self._side_report("item", exc, tag=tag, key=clip(key))
        now = time.time()
        if now - self._last_watchdog >= WATCHDOG_PERIOD_S:
            self._last_watchdog = now
            for r in self._side("watchdog", self.core.watchdog, now) or ():
                self._emit("robot offline (stale)", robot=r)
        self._side("tick", lambda: self._publish(self.core.tick(now)))
        self._log_reports()
        # the snapshot costs O(fleet): refresh a big fleet's less often so it never stalls
        if now - self._last_status >= max(STATUS_PERIOD_S, len(self.core.views) / 2000.0):
            self._last_status = now
            self._side("status", self._refresh, now)
        if now - self._last_compact >= self.cfg.snapshot_every_s:
            self._last_compact = now
            self._side("snapshot", self.core.compact)

    def _side(self, name: str, fn: Callable, *args: object) -> object:
        """Run one side service (status page, gauges, snapshot, HTTP, watchdog); an exception
        is counted as ``side_errors_<name>``, logged at most once per interval, and the loop
        goes on serving. Returns ``fn``'s result, or False when it raised."""
        try:
            return fn(*args)
        except Exception as exc:
            self.core.counters[f"side_errors_{name}"] += 1
            self._side_report(name, exc)
            return False

    def _side_report(self, name: str, exc: BaseException, **fields: object) -> None:
        suppressed = self._side_limiter.offer(name, time.time())
        if suppressed is not None:
            self._emit(
                f"{name} failed",
                logging.ERROR,
                error=clip(repr(exc)),
                suppressed=suppressed,
                **fields,
            )

    def _log_reports(self) -> None:
        """One line for the first rejection of each reason per interval, with its key."""
        reports, self.core.reports = self.core.reports, []
        for reason, key, detail, suppressed in reports:
            self._emit(
                "input rejected",
                logging.WARNING,
                reason=reason,
                key=key,
                detail=detail,
                suppressed=suppressed,
                total=self.core.counters[f"rejected_{reason}"],
            )

    def _publish(self, cmds: list) -> None:
        assert self.transport is not None
        for c in cmds:
            key = keys.cmd(self.cfg.prefix, c.cell, c.robot_id)
            self._side(
                "publish", lambda k=key, c=c: self.transport.put(k, encode_command(c), command=True)
            )
            self._emit(
                "command sent",
                cmd_id=c.cmd_id,
                robot=c.robot_id,
                cell=c.cell,
                action=c.action,
                reason=c.reason,
                attempt=c.attempt,
            )

    def _refresh(self, now: float) -> None:
        st = self.core.status(now)
        rows = list(st["robots"].items())  # sorted by id; the snapshot holds one page of them
        st["robots"] = dict(rows[:STATUS_PAGE])
        st["robots_total"] = len(rows)
        st["page"] = {"offset": 0, "limit": STATUS_PAGE}
        self._rows = rows
        gauges = self.core.gauges()
        # what waits for the loop: the callbacks' queue now, and what its last turn took from
        # inputs it could not empty (zenoh's FIFOs cannot be counted); throughput on its own
        gauges["queue_depth"] = self._q.qsize() + self._backlog
        gauges["drained_last_turn"] = self._drained
        gauges["process_cpu_seconds"] = time.process_time()  # opens no file, unlike psutil
        gauges["journal_entries"] = self.journal.journal_length()
        if self.http is not None:
            gauges["http_connections_active"] = self.http.server.active
        st["gauges"] = gauges
        st["waiting"] = waiting(self.core.scheduler, now)
        st["limits"] = {
            "error_mm": self.cfg.triggers.limit_mm,
            "stale_after_s": self.cfg.stale_after_s,
            "k_per_cell": self.cfg.scheduler.k_per_cell,
        }
        self.trends.update(st, now)
        self._status = st
        self._status_json = json.dumps(st).encode()
        self._summary_json = json.dumps(shard_summary(st, self.transport)).encode()
        self._gauges = gauges
        self._metrics = self.metrics.text()

    def run(self) -> None:
        check_at = time.monotonic() + NO_ROUTE_WARN_S if self.cfg.connect else None
        while not self.stop_event.is_set():
            if self._side("loop", self.step) is False:
                time.sleep(0.01)  # a failing step must not spin the CPU
            if check_at is not None and time.monotonic() >= check_at:
                check_at = None
                self._warn_if_unconnected()

    def _warn_if_unconnected(self) -> None:
        """One warning when --connect reached no router or peer: a shard behind a mistyped
        router port would run dark, reachable by nothing, with no other sign."""
        if self.transport is None or self.transport.peers():
            return
        self._emit(
            f"no session reached at {', '.join(self.cfg.connect)} after {NO_ROUTE_WARN_S:.0f} s "
            "(nothing listening, or its handshake refused); still trying",
            logging.WARNING,
            connect=self.cfg.connect,
        )

    def close(self) -> None:
        try:
            self._side("snapshot", self.core.compact)
        finally:
            if self.http is not None:
                self.http.stop()
            if self.transport is not None:
                self.transport.close()
            self.journal.close()
        self._emit("coordinator stopped", counters=dict(self.core.counters))


def serve(cfg: CoordinatorConfig) -> int:
    """Run until SIGINT or SIGTERM; return the process exit code."""
    fresh = not os.path.exists(cfg.db)
    coord = Coordinator(cfg)
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 PID` dumps every thread's stack

    def on_signal(signum: int, _frame: object) -> None:
        coord._emit("signal received, stopping", signal=signal.Signals(signum).name)
        coord.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        coord.start()
    except BaseException:  # a listen endpoint taken, say: leave no journal this start made
        if coord.transport is not None:
            coord.transport.close()
        coord.journal.close()
        if fresh:
            for path in journal_files(cfg.db):
                with contextlib.suppress(OSError):
                    os.unlink(path)
        raise
    try:
        coord.run()
    finally:
        coord.close()
    return 0
