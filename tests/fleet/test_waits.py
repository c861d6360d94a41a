"""Why a request waits: the scheduler's own rules, named, for the dashboard (plain data)."""

from __future__ import annotations

from fleetcal.fleet.scheduler import Scheduler, SchedulerConfig
from fleetcal.fleet.trends import Trends
from fleetcal.fleet.waits import waiting


def _sched(**cfg) -> Scheduler:
    s = Scheduler(SchedulerConfig(**cfg))
    for r, c in [("a", "c1"), ("b", "c1"), ("x", "c2"), ("y", "c2"), ("z", "c3")]:
        s.observe({"kind": "online", "t": 0.0, "robot": r, "cell": c})
    return s


def _request(s: Scheduler, robot: str, cell: str, sev: float, t: float = 1.0) -> None:
    s.observe(
        {
            "kind": "request",
            "t": t,
            "robot": robot,
            "cell": cell,
            "reason": "limit",
            "severity": sev,
        }
    )


def test_each_blocking_rule_is_named_and_the_free_one_is_due():
    s = _sched(k_per_cell=1, overlaps=SchedulerConfig.pairs([["x", "y"]]), reserve_after_s=100)
    _request(s, "a", "c1", 2.0)
    _request(s, "x", "c2", 2.0)
    for d in s.tick(2.0):
        s.commit(d)  # a and x calibrate
    _request(s, "b", "c1", 1.5)
    s.cfg = SchedulerConfig(
        k_per_cell=2, overlaps=SchedulerConfig.pairs([["x", "y"]]), reserve_after_s=100
    )
    _request(s, "y", "c2", 1.4)
    _request(s, "z", "c3", 1.3)
    s.observe({"kind": "offline", "t": 3.0, "robot": "z"})
    got = {w["robot"]: w for w in waiting(s, 4.0)}
    assert got["b"]["blocked_by"] == "none"  # k is 2 now: b fits next to a
    assert got["y"]["blocked_by"] == "workspace_mutex" and "x" in got["y"]["why"]
    assert got["z"]["blocked_by"] == "offline"
    s.cfg = SchedulerConfig(k_per_cell=1, overlaps=s.cfg.overlaps, reserve_after_s=100)
    got = {w["robot"]: w for w in waiting(s, 4.0)}
    assert got["b"]["blocked_by"] == "k_per_cell" and "held by a" in got["b"]["why"]
    assert got["b"]["waiting_s"] == 3.0
    issued = [d.cmd.robot_id for d in s.tick(4.0) if d.kind == "issue"]
    assert issued == []  # what the scheduler does agrees: nothing may start


def test_an_old_request_reserves_its_neighbour():
    s = _sched(k_per_cell=2, overlaps=SchedulerConfig.pairs([["a", "b"], ["b", "x"]]))
    _request(s, "x", "c2", 2.0, t=0.0)
    for d in s.tick(0.5):
        s.commit(d)  # x calibrates
    _request(s, "b", "c1", 1.0, t=0.0)  # blocked by x (overlap), old: reserves a
    _request(s, "a", "c1", 3.0, t=40.0)
    got = {w["robot"]: w for w in waiting(s, 41.0)}
    assert got["b"]["blocked_by"] == "workspace_mutex"
    assert got["a"]["blocked_by"] == "reserved" and "b" in got["a"]["why"]
    assert all(d.cmd.robot_id != "a" for d in s.tick(41.0) if d.kind == "issue")


def test_trends_are_sampled_per_period_and_bounded():
    tr = Trends(period_s=5.0, points=3, max_robots=2)
    for k in range(8):  # t = 10, 12.5, ..., 27.5
        st = {"robots": {r: {"error_mm": 0.1 * k, "online": True} for r in ("r1", "r2", "r3")}}
        tr.update(st, 10.0 + 2.5 * k)  # every other update is inside the period
    snap = tr.snapshot["robots"]
    assert set(snap) == {"r1", "r2"}
    assert [p[0] for p in snap["r1"]] == [15.0, 20.0, 25.0]  # the last 3 periods
    assert abs(snap["r1"][-1][1] - 0.6) < 1e-12
