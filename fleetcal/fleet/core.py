"""The coordinator's state machine without the network: telemetry in, journaled decisions out.

The daemon feeds it decoded records, acks and liveliness changes and publishes what
:meth:`FleetCore.tick` returns. Every scheduler input is journaled before the scheduler sees it
and every decision before it is committed and returned, so :meth:`FleetCore.restore` after a
crash rebuilds exactly the state the last committed entry describes.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import asdict, dataclass

import numpy as np

from fleetcal.fleet.codec import Ack, Command, Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.detector import TriggerEngine
from fleetcal.fleet.scheduler import Decision, Scheduler
from fleetcal.fleet.store import Journal


@dataclass(slots=True)
class RobotView:
    """What the coordinator last heard from a robot (wall-clock ``last_seen``)."""

    cell: str
    last_seen: float
    seq: int = -1
    state: str = "producing"
    error_m: float = 0.0
    residual_m: float = 0.0
    temperature_k: float = 293.15
    payload_kg: float = 0.0
    sim_time_s: float = 0.0
    records: int = 0
    online: bool = True


class FleetCore:
    def __init__(self, cfg: CoordinatorConfig, journal: Journal) -> None:
        self.cfg = cfg
        self.journal = journal
        self.trigger_cfg = cfg.trigger_config()
        self.limits = cfg.chart_limits()
        self.scheduler = Scheduler(cfg.scheduler_config())
        self.engines: dict[str, TriggerEngine] = {}
        self.views: dict[str, RobotView] = {}
        self.counters: Counter[str] = Counter()
        self.triggers: Counter[str] = Counter()
        self._violations_seen: set[tuple[str, ...]] = set()
        self._last_seq = 0
        self._dirty = False
        self._busy: set[str] = set()  # robots holding a slot, refreshed on every state change
        self._requested_at: dict[str, float] = {}
        self.decision_latency_s: deque[float] = deque(maxlen=2048)

    # ---------------------------------------------------------------- durability
    def restore(self, now: float) -> int:
        """Rebuild the scheduler from snapshot + journal; return the number of entries replayed."""
        snap, entries = self.journal.load()
        if snap is not None:
            self.scheduler = Scheduler.from_snapshot(self.scheduler.cfg, snap)
        for kind, body in entries:
            if kind == "event":
                self.scheduler.observe(body)
            else:
                self.scheduler.commit(_decision(body))
        self.scheduler.resync()
        self._busy = set(self.scheduler.calibrating())
        for robot, info in self.scheduler.robots.items():
            self.views[robot] = RobotView(cell=info.cell, last_seen=now, online=info.online)
        self.counters["restored_entries"] = len(entries)
        return len(entries)

    def _event(self, ev: dict) -> None:
        self._last_seq = self.journal.append("event", ev["t"], ev)
        self.scheduler.observe(ev)
        self._busy = set(self.scheduler.calibrating())
        self._dirty = True

    def compact(self) -> None:
        if self._dirty and self._last_seq:
            self.journal.compact(self.scheduler.snapshot(), self._last_seq)
            self._dirty = False

    # ---------------------------------------------------------------- inputs
    def reject(self, reason: str, n: int = 1) -> None:
        self.counters[f"rejected_{reason}"] += n

    def ingest(self, rec: Telemetry, now: float) -> bool:
        """Take one validated record; return True if it raised a recalibration request."""
        v = self.views.get(rec.robot_id)
        if v is not None and v.cell != rec.cell:
            self.reject("identity")  # a robot id is bound to the cell it was first seen in
            return False
        if v is None:
            v = self.views[rec.robot_id] = RobotView(cell=rec.cell, last_seen=now)
            self._event({"kind": "online", "t": now, "robot": rec.robot_id, "cell": rec.cell})
        elif not v.online:
            v.online = True
            self._event({"kind": "online", "t": now, "robot": rec.robot_id, "cell": rec.cell})
        if rec.seq <= v.seq:
            self.counters["records_out_of_order"] += 1
        elif v.seq >= 0 and rec.seq > v.seq + 1:
            self.counters["records_missing"] += rec.seq - v.seq - 1
        self.counters["records_ingested"] += 1
        v.seq, v.last_seen, v.records = max(v.seq, rec.seq), now, v.records + 1
        v.state, v.error_m, v.residual_m = rec.state, rec.error_ewma_m, rec.residual_rms_m
        v.temperature_k, v.payload_kg = rec.temperature_k, rec.payload_kg
        v.sim_time_s = rec.sim_time_s
        if rec.state != "producing" or rec.robot_id in self._busy:
            return False  # charts watch production only
        eng = self.engines.get(rec.robot_id)
        if eng is None:
            eng = self.engines[rec.robot_id] = TriggerEngine.create(self.trigger_cfg, self.limits)
        trig = eng.observe(
            rec.sim_time_s, rec.error_ewma_m, rec.payload_kg, rec.time_since_calibration_s
        )
        if trig is None:
            return False
        self.triggers[trig.kind] += 1
        self._requested_at.setdefault(rec.robot_id, now)
        self._event(
            {
                "kind": "request",
                "t": now,
                "robot": rec.robot_id,
                "cell": rec.cell,
                "reason": trig.kind,
                "severity": round(trig.severity, 6),
                "value": trig.value,
            }
        )
        return True

    def on_ack(self, ack: Ack, now: float) -> None:
        inf = self.scheduler.inflight.get(ack.cmd_id)
        if inf is None or inf.cmd.robot_id != ack.robot_id:
            self.counters["acks_ignored"] += 1
            return
        self.counters[f"acks_{ack.status}"] += 1
        self._event(
            {
                "kind": "ack",
                "t": now,
                "cmd_id": ack.cmd_id,
                "robot": ack.robot_id,
                "status": ack.status,
            }
        )
        if ack.status in ("done", "rejected") and ack.robot_id in self.engines:
            self.engines[ack.robot_id].reset()

    def on_liveliness(self, robot: str, alive: bool, now: float) -> None:
        v = self.views.get(robot)
        if not alive and v is not None and v.online:
            self._offline(robot, now, "liveliness")

    def order(self, robot: str, action: str, now: float) -> None:
        """An operator's abort or resume for ``robot``."""
        self._event({"kind": "order", "t": now, "robot": robot, "action": action})

    def _offline(self, robot: str, now: float, why: str) -> None:
        self.views[robot].online = False
        self.counters[f"offline_{why}"] += 1
        self._event({"kind": "offline", "t": now, "robot": robot, "why": why})
        if robot in self.engines:
            self.engines[robot].reset()

    def watchdog(self, now: float) -> list[str]:
        """Mark silent robots offline (a frozen process keeps its token alive)."""
        gone = [
            r
            for r, v in self.views.items()
            if v.online and now - v.last_seen > self.cfg.stale_after_s
        ]
        for r in gone:
            self._offline(r, now, "stale")
        self._check_constraints()
        return gone

    def _check_constraints(self) -> None:
        """Count distinct constraint violations seen in the robots' own reported states."""
        by_cell: dict[str, list[str]] = {}
        for r, v in self.views.items():
            if v.online and v.state == "calibrating":
                by_cell.setdefault(v.cell, []).append(r)
        k = self.scheduler.cfg.k_per_cell
        overlaps = self.scheduler.cfg.overlaps
        for cell, rs in by_cell.items():
            found = []
            if len(rs) > k:
                found.append(("k", cell, *sorted(rs)))
            found += [("overlap", *sorted(p)) for p in overlaps if p <= set(rs)]
            for f in found:
                if f not in self._violations_seen:
                    self._violations_seen.add(f)
                    self.counters["constraint_violations"] += 1

    # ---------------------------------------------------------------- decisions
    def tick(self, now: float) -> list[Command]:
        """Journal, then commit, this moment's decisions; return the commands to publish."""
        decisions = self.scheduler.tick(now)
        if not decisions:
            return []
        entries = [
            ("decision", now, {"kind": d.kind, "t": d.t, "cmd": asdict(d.cmd)}) for d in decisions
        ]
        self._last_seq = self.journal.append_many(entries)
        self._dirty = True
        out = []
        for d in decisions:
            self.scheduler.commit(d)
            self.counters[f"decisions_{d.kind}"] += 1
            if d.kind in ("issue", "resend"):
                out.append(d.cmd)
            t_req = self._requested_at.pop(d.cmd.robot_id, None)
            if t_req is not None and d.kind == "issue":
                self.decision_latency_s.append(now - t_req)
        self._busy = set(self.scheduler.calibrating())
        return out

    # ---------------------------------------------------------------- views
    def status(self, now: float) -> dict:
        sched = self.scheduler
        calibrating = sched.calibrating()
        robots = {}
        for r, v in sorted(self.views.items()):
            info = sched.robots.get(r)
            robots[r] = {
                "cell": v.cell,
                "online": v.online,
                "state": v.state if v.online else "offline",
                "error_mm": round(v.error_m * 1e3, 4),
                "seq": v.seq,
                "last_seen_s": round(now - v.last_seen, 3),
                "slot": r in calibrating,
                "pending": sched.requests[r].reason if r in sched.requests else None,
                "calibrations": info.calibrations if info else 0,
            }
        return {
            "schema": "fleetcal.status/1",
            "site": self.cfg.site,
            "t": now,
            "robots": robots,
            "inflight": [
                {**asdict(i.cmd), "accepted": i.accepted} for i in sched.inflight.values()
            ],
            "requests": [asdict(q) for q in sched.requests.values()],
            "counters": dict(self.counters),
            "triggers": dict(self.triggers),
            "chart": asdict(self.limits),
        }

    def gauges(self) -> dict[str, float]:
        online = sum(v.online for v in self.views.values())
        return {
            "robots_known": len(self.views),
            "robots_online": online,
            "robots_calibrating": len(self.scheduler.calibrating()),
            "requests_pending": len(self.scheduler.requests),
            "commands_inflight": len(self.scheduler.inflight),
            "decision_p50_ms": _pct(self.decision_latency_s, 50),
            "decision_p99_ms": _pct(self.decision_latency_s, 99),
            "cusum_h": self.limits.h,
            "ewma_L": self.limits.L,
            "arl0_samples": self.limits.arl0 if math.isfinite(self.limits.arl0) else 0.0,
        }


def _pct(xs: deque[float], q: float) -> float:
    """Percentile in ms of the recent request -> command times inside the coordinator."""
    return float(np.percentile(np.asarray(xs), q) * 1e3) if xs else 0.0


def _decision(body: dict) -> Decision:
    return Decision(body["kind"], Command(**body["cmd"]), float(body["t"]))
