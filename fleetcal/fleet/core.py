"""The coordinator's state machine without the network: telemetry in, journaled decisions out.

The daemon feeds it decoded records, acks and liveliness changes and publishes what
:meth:`FleetCore.tick` returns. Every scheduler input is journaled before the scheduler sees it
and every decision before it is committed and returned, so :meth:`FleetCore.restore` after a
crash rebuilds exactly the state the last committed entry describes.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from fleetcal.fleet.admission import Admission
from fleetcal.fleet.codec import Ack, Command, Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.detector import TriggerEngine
from fleetcal.fleet.rejections import ReportLimiter, clip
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
    heard: bool = True  # False for robots restored from the journal until they speak again
    reported: bool = True  # False for restored robots until their first record (not a token)
    gap_s: float = 0.0  # EWMA of the wall time between this robot's records
    gap_max_s: float = 0.0  # slowly decaying maximum of that gap


#: per record, the remembered maximum gap shrinks by this factor (forgets a stall in ~100)
GAP_MAX_DECAY = 0.98
#: records needed before a robot's own period sets its staleness
MIN_GAPS = 5
#: largest forward seq step accepted from an online robot (10 Hz for almost 3 hours)
MAX_SEQ_JUMP = 100_000
#: largest sim-time step per seq step accepted from an online robot (the factory floor's
#: iterations are 300 s): one record claiming a far future would pause its charts
MAX_SIM_STEP_S = 86_400.0
#: ack statuses that end a command
_FINAL = ("done", "rejected")
#: Records at most kept off a robot's charts after a done ack, when none reports it
FENCE_RECORDS = 3


class FleetCore(Admission):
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
        self.on_decision_latency: Callable[[float], None] | None = None  # e.g. a histogram
        #: rejections worth a log line: (reason, key, detail, suppressed since the last line)
        self.reports: list[tuple[str, str, str, int]] = []
        self._limiter = ReportLimiter(cfg.log_interval_s)
        self._declared = cfg.declared()
        adm = cfg.admission
        self._tokens, self._token_t = float(adm.enrol_burst), 0.0
        self._pending: list[dict] = []  # events journaled together at the next flush
        self._msg_left: int | None = None  # enrolments left in the sample being ingested
        self._evictable: list[str] = []  # eviction candidates, the longest silent last
        self._evict_scan_t = -math.inf
        #: the latest decision (kind, robot, reason, t) for the fleet table
        self.last_decision: dict | None = None
        #: robot -> [command id of its last done/rejected ack, records kept off its charts
        #: since]: until a record reports that command finished, it was sent before the ack
        self._settled: dict[str, list] = {}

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
            if info.retired:
                continue
            if self._declared is not None and self._declared.get(robot) != info.cell:
                # the declaration changed: removed, or moved to another cell (admitted there)
                self._retire(robot, now, "undeclared")
                continue
            self.views[robot] = RobotView(
                cell=info.cell, last_seen=now, online=info.online, heard=False, reported=False
            )
        self.flush()
        self.counters["restored_entries"] = len(entries)
        return len(entries)

    def _event(self, ev: dict) -> None:
        """Queue a scheduler input; :meth:`flush` journals the queue in one transaction, then
        applies it (thousands of robots coming online cost one commit, not thousands)."""
        self._pending.append(ev)

    def flush(self) -> None:
        if not self._pending:
            return
        evs, self._pending = self._pending, []
        self._last_seq = self.journal.append_many([("event", ev["t"], ev) for ev in evs])
        for ev in evs:
            self.scheduler.observe(ev)
        self._busy = set(self.scheduler.calibrating())
        self._dirty = True
        self.counters["journal_commits"] += 1

    def compact(self) -> None:
        self.flush()
        if self._dirty and self._last_seq:
            self.journal.compact(self.scheduler.snapshot(), self._last_seq)
            self._dirty = False

    # ---------------------------------------------------------------- inputs
    def reject(
        self, reason: str, n: int = 1, key: str = "", detail: str = "", now: float = 0.0
    ) -> None:
        """Count ``n`` rejected inputs; the first of each reason per ``log_interval_s`` is
        queued in :attr:`reports` with its key for the daemon to log."""
        self.counters[f"rejected_{reason}"] += n
        suppressed = self._limiter.offer(reason, now or time.time(), n)
        if suppressed is not None and len(self.reports) < 1024:
            self.reports.append((reason, clip(key), clip(detail), suppressed))

    def ingest_many(self, recs: list[Telemetry], now: float) -> bool:
        """Take the records of one sample (a record or a batch): at most
        ``admission.enrol_per_message`` of them enrol new ids. True if any raised a request."""
        self._msg_left = self.cfg.admission.enrol_per_message
        hit = False
        try:
            for rec in recs:
                hit |= self.ingest(rec, now)
        finally:
            self._msg_left = None
        return hit

    def ingest(self, rec: Telemetry, now: float) -> bool:
        """Take one validated record; return True if it raised a recalibration request."""
        v = self.views.get(rec.robot_id)
        if v is not None and v.cell != rec.cell:  # a robot id is bound to its first cell
            self.reject(
                "identity", key=f"{rec.cell}/{rec.robot_id}", detail=f"bound to {v.cell}", now=now
            )
            return False
        if v is None:
            if not self._admit(rec, now):
                return False
            v = self.views[rec.robot_id] = RobotView(cell=rec.cell, last_seen=now)
            self._event({"kind": "online", "t": now, "robot": rec.robot_id, "cell": rec.cell})
        elif not self._in_order(v, rec, now):
            return False
        if not v.online:
            v.online = True
            self._event({"kind": "online", "t": now, "robot": rec.robot_id, "cell": rec.cell})
        if not v.heard:
            self._heard(rec.robot_id, now)
        elif v.records:
            gap = now - v.last_seen
            v.gap_s = gap if v.records == 1 else 0.9 * v.gap_s + 0.1 * gap
            v.gap_max_s = max(gap, v.gap_max_s * GAP_MAX_DECAY)
        if rec.last_cmd_id and (
            rec.last_cmd_status in _FINAL
            or self.scheduler.dropped.get(rec.robot_id) == rec.last_cmd_id  # still running it
        ):
            self._reconcile(rec, now)
        if v.seq >= 0 and rec.seq > v.seq + 1:
            self.counters["records_missing"] += rec.seq - v.seq - 1
        self.counters["records_ingested"] += 1
        v.seq, v.last_seen, v.records = rec.seq, now, v.records + 1
        v.state, v.error_m, v.residual_m = rec.state, rec.error_ewma_m, rec.residual_rms_m
        v.reported = True
        v.temperature_k, v.payload_kg = rec.temperature_k, rec.payload_kg
        v.sim_time_s = rec.sim_time_s
        if self._before_settled(rec):
            return False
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

    def _in_order(self, v: RobotView, rec: Telemetry, now: float) -> bool:
        """Whether a known robot's record may be applied. A seq at or below the last applied
        one is a duplicate or a late record (``stale``: counted, never applied), unless the
        robot restarted: seq 0, or any lower seq after it went offline (a new process starts
        its count again). Far jumps ahead in seq or sim time are refused while it is online."""
        key = f"{rec.cell}/{rec.robot_id}"
        if v.seq < 0:
            return True  # nothing applied since the coordinator started
        if rec.seq <= v.seq:
            if rec.seq < v.seq and (rec.seq == 0 or not v.online):
                self._restarted(rec.robot_id, v)
                return True
            self.counters["records_out_of_order"] += 1
            self.reject("stale", key=key, detail=f"seq {rec.seq} <= {v.seq}", now=now)
            return False
        if not v.online:
            return True  # back after a silence: its clocks may have moved on by any amount
        if rec.seq > v.seq + MAX_SEQ_JUMP:
            # a spoofer setting seq near 2^53 would make every real record "stale"
            self.reject("seq_jump", key=key, detail=str(rec.seq), now=now)
            return False
        if rec.sim_time_s - v.sim_time_s > MAX_SIM_STEP_S * (rec.seq - v.seq):
            self.reject("sim_time_jump", key=key, detail=f"sim_time_s {rec.sim_time_s}", now=now)
            return False
        return True

    def _before_settled(self, rec: Telemetry) -> bool:
        """Whether ``rec`` was sent before the robot's last done/rejected ack: acks overtake
        telemetry (their own FIFO, a higher priority), and such a record, still over the
        limit, would re-arm the trigger its calibration has just cleared. Every record says
        which command its robot last acked, and how (no clock is compared): one that does
        not report the finished command yet is older. A publisher that never reports its
        commands has at most FENCE_RECORDS records kept off the charts after each done."""
        fence = self._settled.get(rec.robot_id)
        if fence is None:
            return False
        reported = rec.last_cmd_id == fence[0] and rec.last_cmd_status in _FINAL
        if reported or fence[1] >= FENCE_RECORDS:
            del self._settled[rec.robot_id]  # the robot is past it: one lookup per record
            return False
        fence[1] += 1
        self.counters["records_before_done"] += 1
        return True

    def _restarted(self, robot: str, v: RobotView) -> None:
        """A new session of the robot: its seq and sim clock start again, so do its charts."""
        self.counters["robot_restarts"] += 1
        v.seq = -1
        self.engines.pop(robot, None)
        self._settled.pop(robot, None)  # a new process: its charts start again anyway

    def _retire(self, robot: str, now: float, why: str) -> None:
        """Forget a robot (journaled: it stays gone after a restart)."""
        self.counters[f"robots_{why}"] += 1
        self.views.pop(robot, None)  # a robot retired at restore has no view yet
        self.engines.pop(robot, None)
        self._requested_at.pop(robot, None)
        self._settled.pop(robot, None)
        self._event({"kind": "retire", "t": now, "robot": robot, "why": why})

    def on_ack(self, ack: Ack, now: float, cell: str | None = None) -> None:
        """An ack from ``.../<cell>/<robot>/ack``; one for a command of another robot or cell
        (a forgery, or a stale one) changes nothing."""
        owner = self._ack_cell(ack.cmd_id, ack.robot_id, ack.status)
        if owner is None:
            self.counters["acks_ignored"] += 1
            return
        if cell is not None and cell != owner:
            self.reject("ack_identity", key=f"{cell}/{ack.robot_id}", detail=ack.cmd_id, now=now)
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
        self.flush()  # acks are rare and free slots: applied at once
        if ack.status in _FINAL:
            self._settled[ack.robot_id] = [ack.cmd_id, 0]
            if ack.robot_id in self.engines:
                self.engines[ack.robot_id].reset()

    def on_liveliness(self, robot: str, alive: bool, now: float, cell: str | None = None) -> None:
        v = self.views.get(robot)
        if v is None or (cell is not None and cell != v.cell):
            return  # not a robot of this fleet, or a token in another robot's cell
        if not alive and v.online:
            self._offline(robot, now, "liveliness")
        elif alive and not v.heard:
            self._heard(robot, now)

    def _heard(self, robot: str, now: float) -> None:
        """First sign of life since a restart: release (re-send) its held commands."""
        v = self.views[robot]
        v.heard, v.last_seen = True, now
        if robot in self.scheduler.held_robots():
            self.counters["resent_on_reconnect"] += 1
            self._event({"kind": "reachable", "t": now, "robot": robot})

    def _ack_cell(self, cmd_id: str, robot: str, status: str) -> str | None:
        """The cell of the open command an ack of ``robot`` answers: one in flight, or the
        recalibration it dropped when it went offline (its done still counts); else None."""
        sched = self.scheduler
        inf = sched.inflight.get(cmd_id)
        if inf is not None:
            return inf.cmd.cell if inf.cmd.robot_id == robot else None
        if sched.awaits_dropped(robot, cmd_id, status):
            return sched.robots[robot].cell
        return None

    def _reconcile(self, rec: Telemetry, now: float) -> None:
        """The robot reports the last command it acted on: a 'done' or 'rejected' ack lost
        while the coordinator was down, or while the robot was marked offline, is recovered
        from telemetry, and so is an 'accepted' for the command dropped while it was offline
        (a command already settled is reported in every record: ignored)."""
        if self._ack_cell(rec.last_cmd_id, rec.robot_id, rec.last_cmd_status) is None:
            return
        self.counters["acks_from_telemetry"] += 1
        self.on_ack(
            Ack(rec.last_cmd_id, rec.robot_id, rec.last_cmd_status, rec.sent_at), now, rec.cell
        )

    def stale_limit(self, v: RobotView) -> float:
        """Silence after which a robot is offline: ``stale_periods`` of its own telemetry
        period (the larger of the gap's EWMA and its decaying maximum), floored at
        ``stale_floor_s`` and capped at ``stale_after_s``; ``restart_grace_s`` for robots not
        heard from since a restart, so they have time to reconnect."""
        cfg = self.cfg
        if not v.heard:
            return max(cfg.restart_grace_s, cfg.stale_after_s)
        if v.records < MIN_GAPS:
            return cfg.stale_after_s
        period = max(v.gap_s, v.gap_max_s)
        return min(cfg.stale_after_s, max(cfg.stale_floor_s, cfg.stale_periods * period))

    def order(self, robot: str, action: str, now: float) -> None:
        """An operator's abort or resume for ``robot``."""
        self._event({"kind": "order", "t": now, "robot": robot, "action": action})
        self.flush()

    def _offline(self, robot: str, now: float, why: str) -> None:
        self.views[robot].online = False
        self.counters[f"offline_{why}"] += 1
        # requeue: its dropped recalibration waits again (journals without it did not)
        self._event({"kind": "offline", "t": now, "robot": robot, "why": why, "requeue": True})
        if robot in self.engines:
            self.engines[robot].reset()

    def watchdog(self, now: float) -> list[str]:
        """Mark silent robots offline (a frozen process keeps its token alive)."""
        gone = [
            r for r, v in self.views.items() if v.online and now - v.last_seen > self.stale_limit(v)
        ]
        for r in gone:
            self._offline(r, now, "stale")
        self.flush()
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
        self.flush()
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
            self.last_decision = {
                "t": now,
                "kind": d.kind,
                "robot": d.cmd.robot_id,
                "reason": d.cmd.reason,
            }
            t_req = self._requested_at.pop(d.cmd.robot_id, None)
            if t_req is not None and d.kind == "issue":
                self.decision_latency_s.append(now - t_req)
                if self.on_decision_latency is not None:
                    self.on_decision_latency(now - t_req)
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
                # null until a robot restored from the journal speaks again: its last
                # values were not journaled, and 0 would read as a calibrated robot
                "error_mm": round(v.error_m * 1e3, 4) if v.reported else None,
                "seq": v.seq if v.reported else None,
                "last_seen_s": round(now - v.last_seen, 3) if v.reported else None,
                "slot": r in calibrating,
                "pending": sched.requests[r].reason if r in sched.requests else None,
                "calibrations": info.calibrations if info else 0,
            }
        return {
            "schema": "fleetcal.status/1",
            "site": self.cfg.site,
            "group": self.cfg.group,
            "prefix": self.cfg.prefix,
            "t": now,
            "robots": robots,
            "inflight": [
                {**asdict(i.cmd), "accepted": i.accepted} for i in sched.inflight.values()
            ],
            "requests": [asdict(q) for q in sched.requests.values()],
            "counters": dict(self.counters),
            "last_decision": self.last_decision,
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
