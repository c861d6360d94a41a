"""Why each waiting recalibration request is not served yet (for the operator dashboard).

Pure: it walks the requests in the scheduler's own order with the scheduler's rules
(scheduler.Scheduler.tick) and names the first rule that holds each one back, without
changing anything.
"""

from __future__ import annotations

from fleetcal.fleet.scheduler import Request, Scheduler


def waiting(sched: Scheduler, now: float) -> list[dict]:
    """One entry per request, in service order: robot, cell, trigger, severity, since,
    ``blocked_by`` (offline | operator_order | k_per_cell | workspace_mutex | reserved |
    none) and a sentence for people."""
    cfg = sched.cfg
    busy = set(sched.calibrating())
    used: dict[str, int] = {}
    for r in busy:
        used[sched.robots[r].cell] = used.get(sched.robots[r].cell, 0) + 1
    holders: dict[str, list[str]] = {}
    for r in busy:
        holders.setdefault(sched.robots[r].cell, []).append(r)
    reserved: dict[str, str] = {}

    def rank(q: Request) -> tuple[bool, float, float]:
        urgent = now - q.since >= cfg.reserve_after_s
        return (not urgent, q.since if urgent else -sched.priority(q, now), q.since)

    out = []
    for req in sorted(sched.requests.values(), key=rank):
        info = sched.robots.get(req.robot)
        blocked, why = "none", "served at the next scheduler tick"
        conflicts = sorted(b for b in busy if frozenset((req.robot, b)) in cfg.overlaps)
        if info is None or not info.online:
            blocked, why = "offline", "robot offline: not scheduled until it is back"
        elif req.robot in sched.orders:
            blocked, why = "operator_order", f"operator {sched.orders[req.robot]} pending"
        elif cfg.k_per_cell - used.get(req.cell, 0) <= 0:
            names = ", ".join(sorted(holders.get(req.cell, []))) or "a reservation"
            blocked = "k_per_cell"
            why = f"cell {req.cell} full ({cfg.k_per_cell} at once): held by {names}"
        elif conflicts:
            blocked = "workspace_mutex"
            why = f"workspace overlaps {', '.join(conflicts)}, calibrating now"
        elif req.robot in reserved:
            blocked = "reserved"
            why = f"held for {reserved[req.robot]}, which has waited longer"
        else:
            busy.add(req.robot)
            used[req.cell] = used.get(req.cell, 0) + 1
            holders.setdefault(req.cell, []).append(req.robot)
        if blocked != "none" and now - req.since >= cfg.reserve_after_s:
            used[req.cell] = used.get(req.cell, 0) + 1
            for p in cfg.overlaps:
                if req.robot in p:
                    for o in p - {req.robot}:
                        reserved.setdefault(o, req.robot)
        out.append(
            {
                "robot": req.robot,
                "cell": req.cell,
                "trigger": req.reason,
                "severity": round(req.severity, 4),
                "since": req.since,
                "waiting_s": round(max(0.0, now - req.since), 3),
                "blocked_by": blocked,
                "why": why,
            }
        )
    return out
