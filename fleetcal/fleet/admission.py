"""Admission of robot ids FleetCore has never seen: the declared fleet, or enrolment under a
registry cap, a token bucket and a per-message limit, with eviction at the cap of ids that
were only ever seen briefly (a stranger's invented ones). A mixin of FleetCore, whose state
it reads and whose reject/_retire it calls; kept apart because it is its own policy."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetcal.fleet.codec import Telemetry
    from fleetcal.fleet.core import RobotView

#: at the registry cap, the list of eviction candidates is rebuilt at most this often
EVICT_SCAN_PERIOD_S = 1.0


class Admission:
    """FleetCore's admission and eviction (see module docstring)."""

    def _admit(self, rec: Telemetry, now: float) -> bool:
        """Admission of an id never seen: the declared fleet, or enrolment under a cap and a
        token-bucket rate. Refused ids leave no trace but a counter (nothing is journaled)."""
        key = f"{rec.cell}/{rec.robot_id}"
        if self._declared is not None:
            cell = self._declared.get(rec.robot_id)
            if cell is None:
                why = f"robot {rec.robot_id!r} is not in the declared fleet (config key fleet)"
                self.reject("admission_unknown", key=key, detail=why, now=now)
                return False
            if cell != rec.cell:
                self.reject("identity", key=key, detail=f"declared in {cell}", now=now)
                return False
            return True
        adm = self.cfg.admission
        if self._msg_left is not None and self._msg_left <= 0:
            detail = f"{adm.enrol_per_message} per message"
            self.reject("admission_rate", key=key, detail=detail, now=now)
            return False
        self._tokens = min(
            float(adm.enrol_burst), self._tokens + (now - self._token_t) * adm.enrol_per_s
        )
        self._token_t = now
        if self._tokens < 1.0:
            self.reject("admission_rate", key=key, detail=f"{adm.enrol_per_s}/s", now=now)
            return False
        if len(self.views) >= adm.max_robots and not self._evict_one(now):
            self.reject("admission_cap", key=key, detail=f"{adm.max_robots} robots", now=now)
            return False
        self._tokens -= 1.0
        if self._msg_left is not None:
            self._msg_left -= 1
        return True

    def _evictable_now(self, robot: str, v: RobotView, now: float) -> bool:
        """Seen only briefly, silent past the TTL, never calibrated, nothing in flight or
        waiting, and not declared: most likely an id a stranger made up."""
        adm = self.cfg.admission
        sched = self.scheduler
        if v.records >= adm.evict_max_records or now - v.last_seen <= adm.evict_after_s:
            return False
        if self._declared is not None and robot in self._declared:
            return False
        info = sched.robots.get(robot)
        if robot in sched.requests or (info is not None and info.calibrations > 0):
            return False
        return all(i.cmd.robot_id != robot for i in sched.inflight.values())

    def _evict_one(self, now: float) -> bool:
        """At the cap: retire the longest-silent evictable robot, if any (the candidate list is
        rebuilt at most every EVICT_SCAN_PERIOD_S, so a flood of strangers costs no O(fleet)
        scan per id)."""
        if not self._evictable and now - self._evict_scan_t >= EVICT_SCAN_PERIOD_S:
            self._evict_scan_t = now
            found = [
                (v.last_seen, r) for r, v in self.views.items() if self._evictable_now(r, v, now)
            ]
            self._evictable = [r for _, r in sorted(found, reverse=True)]
        while self._evictable:
            robot = self._evictable.pop()
            v = self.views.get(robot)
            if v is not None and self._evictable_now(robot, v, now):
                self._retire(robot, now, "evicted")
                return True
        return False
