"""The coordinator daemon: a thin shell that moves bytes between zenoh and :class:`FleetCore`.

Zenoh callbacks only enqueue; one loop thread decodes, updates the core, runs the watchdog and
publishes the journaled commands, so the core needs no locks. Status (zenoh queryable and HTTP)
is served from a snapshot the loop refreshes. SIGINT/SIGTERM stop the loop, snapshot the journal
and close the session. Logs are JSON lines on stderr.
"""

from __future__ import annotations

import faulthandler
import json
import logging
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable

import psutil

from fleetcal.fleet import keys
from fleetcal.fleet.codec import (
    CodecError,
    decode_ack,
    decode_batch,
    decode_telemetry,
    encode_command,
)
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.core import FleetCore
from fleetcal.fleet.http_status import StatusServer, prometheus_text
from fleetcal.fleet.store import Journal
from fleetcal.fleet.transport import Transport, make_config

MAX_QUEUE = 200_000
CHANNEL_CAPACITY = 65_536
MAX_BATCH_ITEMS = 20_000
STATUS_PERIOD_S = 0.5
WATCHDOG_PERIOD_S = 0.1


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


class Coordinator:
    def __init__(self, cfg: CoordinatorConfig, log: logging.Logger | None = None) -> None:
        self.cfg = cfg
        self.log = log or json_logger()
        self.stop_event = threading.Event()
        self._q: queue.SimpleQueue[tuple[str, str, bytes]] = queue.SimpleQueue()
        self.journal = Journal(cfg.db, fsync=cfg.fsync)
        self.core = FleetCore(cfg, self.journal)
        self.transport: Transport | None = None
        self.http: StatusServer | None = None
        self._polls: list[tuple[str, Callable[[], tuple[str, bytes] | None]]] = []
        self._status_json = b"{}"
        self._status: dict = {}
        self._metrics = ""
        self._proc = psutil.Process()
        self._last_watchdog = self._last_compact = self._last_status = time.time()

    def _emit(self, msg: str, level: int = logging.INFO, **fields: object) -> None:
        self.log.log(level, msg, extra={"fields": fields})

    # ---------------------------------------------------------------- setup
    def start(self) -> None:
        cfg, site = self.cfg, self.cfg.site
        replayed = self.core.restore(time.time())
        a = cfg.auth
        zcfg = make_config(
            mode="router" if cfg.router else "peer",
            listen=cfg.listen,
            connect=cfg.connect,
            user=a.user,
            password=a.password,
            dictionary_file=a.dictionary_file,
            access_control=cfg.access_control,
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
        t.queryable(keys.status(site), lambda _params: self._status_json)
        t.queryable(f"{keys.ROOT}/{site}/coordinator/control", self._control)
        if cfg.http_port:
            self.http = StatusServer(cfg.http_port, lambda: self._status, lambda: self._metrics)
            self.http.start()
        self._refresh(time.time())
        self._emit(
            "coordinator started",
            site=site,
            listen=cfg.listen,
            mode="router" if cfg.router else "peer",
            db=cfg.db,
            replayed=replayed,
            http_port=self.http.port if self.http else None,
            cusum_h=round(self.core.limits.h, 3),
            ewma_L=round(self.core.limits.L, 3),
            arl0=self.core.limits.arl0,
        )

    def _enqueue(self, tag: str, key: str, payload: bytes) -> None:
        if self._q.qsize() >= MAX_QUEUE:
            self.core.counters["rejected_overload"] += 1
            return
        self.core.counters[f"queued_{tag}"] += 1
        self._q.put((tag, key, payload))

    def _control(self, params: str) -> bytes:
        """``.../coordinator/control?action=abort;robot=r1``: queue an operator order."""
        kv = dict(p.split("=", 1) for p in params.split(";") if "=" in p)
        action, robot = kv.get("action"), kv.get("robot")
        if action not in ("abort", "resume") or not keys.valid_name(robot):
            return json.dumps({"ok": False, "error": "need action=abort|resume;robot=ID"}).encode()
        self._enqueue("order", robot or "", (action or "").encode())
        return json.dumps({"ok": True, "queued": {"action": action, "robot": robot}}).encode()

    # ---------------------------------------------------------------- loop
    def _handle(self, tag: str, key: str, payload: bytes, now: float) -> bool:
        """Process one queued item; True if the scheduler may have something new to decide."""
        core = self.core
        parts = keys.parse(key)
        if tag == "tel":
            _site, cell, robot, _ = parts
            try:
                rec = decode_telemetry(payload, cell, robot)
            except CodecError as exc:
                core.reject(exc.reason)
                return False
            return core.ingest(rec, now)
        if tag == "batch":
            try:
                res = decode_batch(payload, parts[1])
            except CodecError as exc:
                core.reject(exc.reason)
                return False
            for reason, n in res.rejected.items():
                core.reject(reason, n)
            hit = False
            for rec in res.records:
                hit |= core.ingest(rec, now)
            return hit
        if tag == "ack":
            try:
                ack = decode_ack(payload, parts[2])
            except CodecError as exc:
                core.reject(f"ack_{exc.reason}")
                return False
            core.on_ack(ack, now)
            return True
        if tag == "live":
            if len(parts) == 3:
                core.on_liveliness(parts[2], bool(payload), now)
            return not payload
        if tag == "order":
            core.order(key, payload.decode(), now)
            return True
        return False

    def _collect(self, timeout_s: float) -> list[tuple[str, str, bytes]]:
        items: list[tuple[str, str, bytes]] = []
        for tag, poll in self._polls:  # acks first: they free slots
            while len(items) < MAX_BATCH_ITEMS:
                got = poll()
                if got is None:
                    break
                items.append((tag, got[0], got[1]))
        try:  # never block in SimpleQueue.get: a plain sleep stays responsive to signals
            for _ in range(MAX_BATCH_ITEMS):
                items.append(self._q.get_nowait())
        except queue.Empty:
            pass
        if not items:
            time.sleep(timeout_s)
        return items

    def step(self, timeout_s: float = 0.002) -> None:
        """One loop iteration: drain the inputs, decide, publish, housekeeping."""
        items = self._collect(timeout_s)
        now = time.time()
        for tag, key, payload in items:
            try:
                if self._handle(tag, key, payload, now):
                    # decide at once rather than after the rest of a large batch
                    self._publish(self.core.tick(time.time()))
            except Exception as exc:  # one bad sample must never stop the fleet's coordinator
                self.core.counters["internal_errors"] += 1
                self._emit("item failed", logging.ERROR, tag=tag, key=key, error=repr(exc))
        now = time.time()
        if now - self._last_watchdog >= WATCHDOG_PERIOD_S:
            self._last_watchdog = now
            for r in self.core.watchdog(now):
                self._emit("robot offline (stale)", robot=r)
        self._publish(self.core.tick(now))
        # the snapshot costs O(fleet): refresh a big fleet's less often so it never stalls
        if now - self._last_status >= max(STATUS_PERIOD_S, len(self.core.views) / 2000.0):
            self._refresh(now)
        if now - self._last_compact >= self.cfg.snapshot_every_s:
            self._last_compact = now
            self.core.compact()

    def _publish(self, cmds: list) -> None:
        assert self.transport is not None
        for c in cmds:
            self.transport.put(
                keys.cmd(self.cfg.site, c.cell, c.robot_id), encode_command(c), command=True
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
        self._last_status = now
        st = self.core.status(now)
        gauges = self.core.gauges()
        gauges["queue_depth"] = self._q.qsize()
        gauges["process_cpu_seconds"] = sum(self._proc.cpu_times()[:2])
        gauges["journal_entries"] = self.journal.journal_length()
        st["gauges"] = gauges
        self._status = st
        self._status_json = json.dumps(st).encode()
        self._metrics = prometheus_text(self.core.counters, gauges)

    def run(self) -> None:
        while not self.stop_event.is_set():
            self.step()

    def close(self) -> None:
        try:
            self.core.compact()
        finally:
            if self.http is not None:
                self.http.stop()
            if self.transport is not None:
                self.transport.close()
            self.journal.close()
        self._emit("coordinator stopped", counters=dict(self.core.counters))


def serve(cfg: CoordinatorConfig) -> int:
    """Run until SIGINT or SIGTERM; return the process exit code."""
    coord = Coordinator(cfg)
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 PID` dumps every thread's stack

    def on_signal(signum: int, _frame: object) -> None:
        coord._emit("signal received, stopping", signal=signal.Signals(signum).name)
        coord.stop_event.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    coord.start()
    try:
        coord.run()
    finally:
        coord.close()
    return 0
