"""Each robot's reported error over the last minutes, sampled from the status snapshot, for the
dashboard's sparklines. Bounded: ``points`` samples per robot, at most ``max_robots`` robots
(the earliest seen), so memory stays flat whatever the fleet or a stranger does."""

from __future__ import annotations

from collections import deque

PERIOD_S = 5.0
POINTS = 60  # 5 minutes at 5 s
MAX_ROBOTS = 2000


class Trends:
    def __init__(
        self, period_s: float = PERIOD_S, points: int = POINTS, max_robots: int = MAX_ROBOTS
    ) -> None:
        self.period_s, self.points, self.max_robots = period_s, points, max_robots
        self._series: dict[str, deque[tuple[float, float]]] = {}
        self._last = float("-inf")
        self.snapshot: dict = {"period_s": period_s, "robots": {}}

    def update(self, status: dict, now: float) -> None:
        """Sample every robot's ``error_mm`` once per period; rebuild the served snapshot."""
        if now - self._last < self.period_s:
            return
        self._last = now
        for robot, v in status.get("robots", {}).items():
            s = self._series.get(robot)
            if s is None:
                if len(self._series) >= self.max_robots:
                    continue
                s = self._series[robot] = deque(maxlen=self.points)
            s.append((round(now, 3), v["error_mm"] if v.get("online", True) else None))
        self.snapshot = {
            "period_s": self.period_s,
            "t": now,
            "robots": {r: [list(p) for p in s] for r, s in self._series.items()},
        }
