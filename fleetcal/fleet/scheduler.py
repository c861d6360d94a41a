"""Who recalibrates when: plain data in, decisions out (pure, deterministic, no I/O).

The coordinator feeds :meth:`Scheduler.observe` with journaled events (requests, acks,
online/offline, operator orders) and asks :meth:`Scheduler.tick` for proposals. A proposal
changes nothing until :meth:`Scheduler.commit` applies it, so the daemon can journal it first;
replaying the journal (events via ``observe``, decisions via ``commit``) rebuilds the same state.

Constraints: at most ``k_per_cell`` recalibrations in flight per cell, arms whose workspaces
overlap never together. Order: severity plus ``aging_per_s`` x waiting time. No starvation: a
request waiting for ``reserve_after_s`` moves ahead of younger ones (oldest first) and, if
blocked, reserves its slot and its neighbours, so nothing new that conflicts with it can start;
in-flight work ends (done, timeout or offline) in bounded time, so it is then served.

A robot going offline mid-calibration gets its request queued again, and the dropped command's
id is remembered: its robot may still finish it, and a later done for that id (ack or telemetry)
settles the request instead of calibrating twice.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

from fleetcal.fleet.codec import Command


@dataclass(frozen=True, slots=True)
class SchedulerConfig:
    k_per_cell: int = 1
    overlaps: frozenset[frozenset[str]] = frozenset()
    ack_timeout_s: float = 0.5
    max_attempts: int = 6
    calibration_timeout_s: float = 600.0
    aging_per_s: float = 0.01
    reserve_after_s: float = 30.0

    @staticmethod
    def pairs(pairs: list[tuple[str, str]] | list[list[str]]) -> frozenset[frozenset[str]]:
        return frozenset(frozenset(p) for p in pairs if len(set(p)) == 2)


@dataclass(slots=True)
class Request:
    robot: str
    cell: str
    reason: str
    severity: float
    since: float


@dataclass(slots=True)
class Inflight:
    cmd: Command
    sent_at: float
    accepted: bool = False
    accepted_at: float = 0.0
    request: Request | None = None  # restored if the command expires unacknowledged
    #: after a coordinator restart: not re-sent (nor expired, nor timed out) until the robot is
    #: heard from again, so re-sends to a robot that has not reconnected burn no attempts
    held: bool = False


@dataclass(slots=True)
class RobotInfo:
    cell: str
    online: bool = True
    last_calibrated_at: float | None = None
    calibrations: int = 0
    next_cmd: int = 1
    #: left the fleet (undeclared, or evicted); kept only so its command ids are never reused
    retired: bool = False


def _request_of(cmd: Command) -> Request:
    """The request a command served (journals from before requests were kept in flight)."""
    return Request(cmd.robot_id, cmd.cell, cmd.reason, cmd.severity, cmd.issued_at)


@dataclass(frozen=True, slots=True)
class Decision:
    """kind: issue | resend | expire | timeout. ``cmd`` carries the attempt it is sent as."""

    kind: str
    cmd: Command
    t: float


@dataclass(slots=True)
class Scheduler:
    cfg: SchedulerConfig = field(default_factory=SchedulerConfig)
    robots: dict[str, RobotInfo] = field(default_factory=dict)
    requests: dict[str, Request] = field(default_factory=dict)
    inflight: dict[str, Inflight] = field(default_factory=dict)  # by cmd_id
    orders: dict[str, str] = field(default_factory=dict)  # robot -> abort | resume, to send
    #: robot -> id of the recalibration dropped when it went offline: a later done still counts
    dropped: dict[str, str] = field(default_factory=dict)

    # ---------------------------------------------------------------- events
    def observe(self, ev: dict) -> list[str]:
        """Apply one journaled event (a dict with ``kind`` and ``t``); return notes for logs."""
        kind, t = ev["kind"], float(ev["t"])
        if kind == "online":
            info = self.robots.setdefault(ev["robot"], RobotInfo(cell=ev["cell"]))
            # a retired robot admitted again may come back in another (declared) cell
            info.online, info.retired, info.cell = True, False, ev["cell"]
            return []
        if kind == "offline":
            # journals from before re-queueing have no flag: their robots' requests were gone
            return self._offline(ev["robot"], requeue=bool(ev.get("requeue")))
        if kind == "retire":
            return self._retire(ev["robot"])
        if kind == "request":
            return self._request(Request(ev["robot"], ev["cell"], ev["reason"], ev["severity"], t))
        if kind == "ack":
            return self._ack(ev["cmd_id"], ev["status"], t, ev.get("robot", ""))
        if kind == "order":
            return self._order(ev["robot"], ev["action"])
        if kind == "reachable":
            return self._reachable(ev["robot"])
        raise ValueError(f"unknown event kind {kind!r}")

    def _request(self, req: Request) -> list[str]:
        self.robots.setdefault(req.robot, RobotInfo(cell=req.cell))
        if self._recal_of(req.robot) is not None:
            return [f"{req.robot}: already calibrating, {req.reason} ignored"]
        old = self.requests.get(req.robot)
        if old is None:
            self.requests[req.robot] = req
        elif req.severity > old.severity:  # escalate, keep the original waiting time
            old.severity, old.reason = req.severity, req.reason
        return []

    def _order(self, robot: str, action: str) -> list[str]:
        """An operator's abort or resume, for a robot of the fleet only (a retired one is
        answered like an unknown one). An abort also cancels the robot's waiting request: it
        would otherwise be issued again right after the abort."""
        info = self.robots.get(robot)
        if info is None or info.retired or action not in ("abort", "resume"):
            return []
        self.orders[robot] = action
        if action == "abort":
            self.requests.pop(robot, None)
        return []

    def _offline(self, robot: str, requeue: bool = False) -> list[str]:
        """Free the robot's slots. A dropped recalibration is remembered by id and, with
        ``requeue``, its request waits again to be served once the robot is back."""
        info = self.robots.get(robot)
        if info is None:
            return []
        info.online = False
        notes = []
        for cid, inf in list(self.inflight.items()):
            if inf.cmd.robot_id != robot:
                continue
            del self.inflight[cid]
            notes.append(f"{robot}: offline, {cid} dropped, slot freed")
            if inf.cmd.action == "recalibrate":
                self.dropped[robot] = cid
                if requeue:  # still needed: served when it is back, unless it finishes
                    self.requests.setdefault(robot, inf.request or _request_of(inf.cmd))
        return notes

    def _retire(self, robot: str) -> list[str]:
        """The robot leaves the fleet: its requests, orders and commands go. A robot that was
        never commanded leaves no trace; one that was keeps its counters (ids stay unique)."""
        info = self.robots.get(robot)
        if info is None:
            return []
        self.requests.pop(robot, None)
        self.orders.pop(robot, None)
        self.dropped.pop(robot, None)
        for cid in [c for c, i in self.inflight.items() if i.cmd.robot_id == robot]:
            del self.inflight[cid]
        if info.next_cmd == 1 and info.calibrations == 0:
            del self.robots[robot]
        else:
            info.retired, info.online = True, False
        return [f"{robot}: retired"]

    def _reachable(self, robot: str) -> list[str]:
        """The robot was heard from after a restart: re-send its held commands now."""
        notes = []
        for cid, inf in self.inflight.items():
            if inf.cmd.robot_id == robot and inf.held:
                inf.held, inf.accepted, inf.sent_at = False, False, float("-inf")
                notes.append(f"{robot}: {cid} re-sent on reconnection")
        return notes

    def held_robots(self) -> set[str]:
        return {i.cmd.robot_id for i in self.inflight.values() if i.held}

    def _ack(self, cmd_id: str, status: str, t: float, robot: str = "") -> list[str]:
        inf = self.inflight.get(cmd_id)
        if inf is None:
            if robot and self.awaits_dropped(robot, cmd_id, status):
                return self._dropped_ended(robot, cmd_id, status, t)
            return []  # duplicate or late ack: idempotent
        robot = inf.cmd.robot_id
        if inf.cmd.action != "recalibrate" or status in ("done", "rejected"):
            del self.inflight[cmd_id]
            if inf.cmd.action == "recalibrate" and status == "done":
                self._calibrated(robot, t)
            return [f"{robot}: {cmd_id} {status}"]
        if not inf.accepted:
            inf.accepted, inf.accepted_at = True, t
        return []

    def _calibrated(self, robot: str, t: float) -> None:
        info = self.robots[robot]
        info.last_calibrated_at = t
        info.calibrations += 1

    def awaits_dropped(self, robot: str, cmd_id: str, status: str) -> bool:
        """Whether ``status`` settles the recalibration ``robot`` dropped when it went
        offline: it finished (done, rejected) or is still running it (accepted)."""
        return status in ("accepted", "done", "rejected") and self.dropped.get(robot) == cmd_id

    def _dropped_ended(self, robot: str, cmd_id: str, status: str, t: float) -> list[str]:
        """The robot answers the command dropped while it was offline: done settles its
        re-queued request (no second calibration); rejected leaves the request waiting;
        accepted (it is still calibrating) puts the command in flight again, holding its slot,
        unless another recalibration was sent to it meanwhile."""
        del self.dropped[robot]
        if status == "accepted":
            if self._recal_of(robot) is not None or robot not in self.robots:
                return [f"{robot}: {cmd_id} still running, superseded"]
            cell = self.robots[robot].cell
            cmd = Command(cmd_id, robot, cell, "recalibrate", "resumed", 0.0, 1, t)
            request = self.requests.pop(robot, None)
            self.inflight[cmd_id] = Inflight(cmd, t, True, t, request)
            return [f"{robot}: {cmd_id} still running after it was dropped: in flight again"]
        if status == "done":
            self.requests.pop(robot, None)
            self._calibrated(robot, t)
        return [f"{robot}: {cmd_id} {status} after it was dropped"]

    # ---------------------------------------------------------------- queries
    def _recal_of(self, robot: str) -> Inflight | None:
        for inf in self.inflight.values():
            if inf.cmd.robot_id == robot and inf.cmd.action == "recalibrate":
                return inf
        return None

    def calibrating(self) -> dict[str, str]:
        """Robots holding a calibration slot -> their cell."""
        return {
            i.cmd.robot_id: i.cmd.cell
            for i in self.inflight.values()
            if i.cmd.action == "recalibrate"
        }

    def priority(self, req: Request, now: float) -> float:
        return req.severity + self.cfg.aging_per_s * max(0.0, now - req.since)

    def _conflicts(self, robot: str, busy: set[str]) -> bool:
        return any(frozenset((robot, b)) in self.cfg.overlaps for b in busy)

    # ---------------------------------------------------------------- decisions
    def _new_cmd(self, robot: str, action: str, reason: str, severity: float, now: float):
        info = self.robots[robot]
        return Command(
            cmd_id=f"{robot}-{info.next_cmd}",
            robot_id=robot,
            cell=info.cell,
            action=action,
            reason=reason,
            severity=round(severity, 6),
            attempt=1,
            issued_at=now,
        )

    def tick(self, now: float) -> list[Decision]:
        """Propose what to do now; nothing changes until each decision is committed."""
        out: list[Decision] = []
        cfg = self.cfg
        aborting = {r for r, a in self.orders.items() if a == "abort"}
        for inf in self.inflight.values():
            c = inf.cmd
            if c.robot_id in aborting or inf.held:
                continue  # its abort (below) ends this command; held: robot not back yet
            if inf.accepted:
                if now - inf.accepted_at > cfg.calibration_timeout_s:
                    out.append(Decision("timeout", c, now))
            elif now - inf.sent_at > cfg.ack_timeout_s * min(2 ** (c.attempt - 1), 8):
                if c.attempt >= cfg.max_attempts:
                    out.append(Decision("expire", c, now))
                else:
                    out.append(Decision("resend", replace(c, attempt=c.attempt + 1), now))
        pending_ids = {d.cmd.robot_id for d in out if d.kind in ("expire", "timeout")}
        pending_ids |= aborting
        for robot, action in self.orders.items():
            if not self.robots[robot].online:
                continue  # held until the robot is back: nobody would receive it
            out.append(Decision("issue", self._new_cmd(robot, action, "operator", 0.0, now), now))
        busy = {r for r in self.calibrating() if r not in pending_ids}
        used: dict[str, int] = {}
        for r in busy:
            cell = self.robots[r].cell
            used[cell] = used.get(cell, 0) + 1
        reserved: set[str] = set()

        # Requests waiting past reserve_after_s go first, oldest first: they are served or
        # hold their resources before anything younger may take them.
        def rank(q: Request) -> tuple[bool, float, float]:
            urgent = now - q.since >= cfg.reserve_after_s
            return (not urgent, q.since if urgent else -self.priority(q, now), q.since)

        order = sorted(self.requests.values(), key=rank)
        for req in order:
            info = self.robots[req.robot]
            if not info.online or req.robot in self.orders or req.robot in busy:
                continue
            free = cfg.k_per_cell - used.get(req.cell, 0)
            if free > 0 and req.robot not in reserved and not self._conflicts(req.robot, busy):
                cmd = self._new_cmd(req.robot, "recalibrate", req.reason, req.severity, now)
                out.append(Decision("issue", cmd, now))
                busy.add(req.robot)
                used[req.cell] = used.get(req.cell, 0) + 1
            elif now - req.since >= cfg.reserve_after_s:
                used[req.cell] = used.get(req.cell, 0) + 1  # hold a slot for it
                reserved.update(o for p in cfg.overlaps if req.robot in p for o in p)
                reserved.discard(req.robot)
        return out

    def commit(self, d: Decision) -> None:
        """Apply a (journaled) decision to the state."""
        c = d.cmd
        if d.kind == "issue":
            info = self.robots[c.robot_id]
            info.next_cmd += 1
            if c.action == "recalibrate":
                req = self.requests.pop(c.robot_id, None)
                self.inflight[c.cmd_id] = Inflight(c, d.t, request=req)
            else:
                self.orders.pop(c.robot_id, None)
                if c.action == "abort":  # the aborted calibration frees its slot now
                    self.requests.pop(c.robot_id, None)  # and is not issued again
                    for cid, inf in list(self.inflight.items()):
                        if inf.cmd.robot_id == c.robot_id and inf.cmd.action == "recalibrate":
                            del self.inflight[cid]
                self.inflight[c.cmd_id] = Inflight(c, d.t)
        elif d.kind == "resend":
            inf = self.inflight.get(c.cmd_id)
            if inf is not None:
                inf.cmd, inf.sent_at = c, d.t
        elif d.kind in ("expire", "timeout"):
            inf = self.inflight.pop(c.cmd_id, None)
            if d.kind == "expire" and inf is not None and inf.request is not None:
                self.requests.setdefault(c.robot_id, inf.request)
        else:
            raise ValueError(f"unknown decision kind {d.kind!r}")

    def resync(self) -> None:
        """After a coordinator restart: hold every in-flight command until its robot is heard
        from again (liveliness or telemetry: a ``reachable`` event), then re-send it with its
        own id, so robots act once and a 'done' that arrived while the coordinator was down is
        simply re-acked. Sending at start-up would reach robots that have not reconnected yet
        and burn an attempt each restart."""
        for inf in self.inflight.values():
            inf.held = True

    # ---------------------------------------------------------------- snapshot
    def snapshot(self) -> dict:
        return {
            "robots": {r: asdict(i) for r, i in self.robots.items()},
            "requests": {r: asdict(q) for r, q in self.requests.items()},
            "inflight": {c: asdict(i) for c, i in self.inflight.items()},
            "orders": dict(self.orders),
            "dropped": dict(self.dropped),
        }

    @classmethod
    def from_snapshot(cls, cfg: SchedulerConfig, snap: dict) -> Scheduler:
        s = cls(cfg)
        s.robots = {r: RobotInfo(**i) for r, i in snap.get("robots", {}).items()}
        s.requests = {r: Request(**q) for r, q in snap.get("requests", {}).items()}
        for cid, i0 in snap.get("inflight", {}).items():
            i = dict(i0)
            req = i.pop("request")
            s.inflight[cid] = Inflight(
                cmd=Command(**i.pop("cmd")), request=Request(**req) if req else None, **i
            )
        s.orders = dict(snap.get("orders", {}))
        s.dropped = dict(snap.get("dropped", {}))
        return s
