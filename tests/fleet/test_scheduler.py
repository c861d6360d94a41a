"""Scheduler on plain data: constraints, priority, starvation, idempotence, re-sends."""

import pytest

from fleetcal.fleet.scheduler import Scheduler, SchedulerConfig


def make(k=1, overlaps=(), **kw) -> Scheduler:
    cfg = SchedulerConfig(k_per_cell=k, overlaps=SchedulerConfig.pairs(list(overlaps)), **kw)
    return Scheduler(cfg)


def online(s: Scheduler, robots, cell="c1", t=0.0):
    for r in robots:
        s.observe({"kind": "online", "t": t, "robot": r, "cell": cell})


def request(s, robot, severity, t, cell="c1", reason="limit"):
    s.observe(
        {
            "kind": "request",
            "t": t,
            "robot": robot,
            "cell": cell,
            "reason": reason,
            "severity": severity,
        }
    )


def step(s: Scheduler, now: float):
    ds = s.tick(now)
    for d in ds:
        s.commit(d)
    return ds


def ack(s, cmd_id, status, t):
    s.observe({"kind": "ack", "t": t, "cmd_id": cmd_id, "status": status})


def issued(ds):
    return [d.cmd.robot_id for d in ds if d.kind == "issue"]


def test_k_per_cell_and_severity_order():
    s = make(k=2)
    online(s, ["a", "b", "c", "d"])
    for r, sev in [("a", 1.0), ("b", 3.0), ("c", 2.0), ("d", 0.5)]:
        request(s, r, sev, 0.0)
    assert issued(step(s, 1.0)) == ["b", "c"]
    assert issued(step(s, 1.1)) == []  # cell full
    ack(s, "b-1", "done", 2.0)
    assert issued(step(s, 2.1)) == ["a"]


def test_overlap_never_together():
    s = make(k=3, overlaps=[("a", "b"), ("b", "c")])
    online(s, ["a", "b", "c", "d"])
    for r, sev in [("a", 1.0), ("b", 3.0), ("c", 2.0), ("d", 0.5)]:
        request(s, r, sev, 0.0)
    assert issued(step(s, 0.1)) == ["b", "d"]
    ack(s, "b-1", "done", 1.0)
    assert issued(step(s, 1.1)) == ["c", "a"]


def test_waiting_time_ages_priority():
    s = make(k=1, aging_per_s=0.1)
    online(s, ["old", "new", "x"])
    request(s, "x", 5.0, 0.0)
    request(s, "old", 0.5, 0.0)
    assert issued(step(s, 0.0)) == ["x"]
    request(s, "new", 1.5, 20.0)
    ack(s, "x-1", "done", 20.0)
    # old: 0.5 + 0.1*20 = 2.5 beats new: 1.5 + 0 = 1.5
    assert issued(step(s, 20.0)) == ["old"]


def test_no_starvation_between_overlapping_neighbours():
    """b overlaps a and c, which keep asking with higher severity; b still gets its turn."""
    s = make(k=2, overlaps=[("a", "b"), ("b", "c")], reserve_after_s=10.0, aging_per_s=0.0)
    online(s, ["a", "b", "c"])
    request(s, "b", 0.1, 0.0)
    served_b = None
    t = 0.0
    while t < 200 and served_b is None:
        for r in ("a", "c"):
            request(s, r, 5.0, t)
        for d in step(s, t):
            ack(s, d.cmd.cmd_id, "accepted", t)
            if d.kind == "issue" and d.cmd.robot_id == "b":
                served_b = t
        for cid, inf in list(s.inflight.items()):  # each calibration lasts 3 s
            if t - inf.accepted_at >= 3.0:
                ack(s, cid, "done", t)
        t += 0.5
    # without reservation a and c would alternate forever; with it b waits at most
    # reserve_after_s plus one calibration of its neighbours
    assert served_b is not None and served_b <= 10.0 + 3.5


def test_idempotent_ids_resend_and_expire():
    s = make(ack_timeout_s=1.0, max_attempts=3)
    online(s, ["a"])
    request(s, "a", 1.0, 0.0)
    (d,) = step(s, 0.0)
    assert (d.kind, d.cmd.cmd_id, d.cmd.attempt) == ("issue", "a-1", 1)
    request(s, "a", 9.0, 0.1)  # already in flight: no second command
    assert step(s, 0.5) == []
    (d,) = step(s, 1.1)
    assert (d.kind, d.cmd.cmd_id, d.cmd.attempt) == ("resend", "a-1", 2)
    (d,) = step(s, 3.2)  # back-off doubles: 2 s
    assert (d.kind, d.cmd.attempt) == ("resend", 3)
    (d,) = step(s, 7.3)
    assert d.kind == "expire" and not s.inflight
    (d,) = step(s, 7.4)  # the request was kept; a new id, never a reused one
    assert (d.kind, d.cmd.cmd_id) == ("issue", "a-2")


def test_acks_accept_then_done_and_duplicates_ignored():
    s = make()
    online(s, ["a"])
    request(s, "a", 1.0, 0.0)
    step(s, 0.0)
    ack(s, "a-1", "accepted", 0.1)
    assert step(s, 5.0) == []  # accepted: no re-send
    ack(s, "a-1", "done", 6.0)
    ack(s, "a-1", "done", 6.1)  # duplicate
    assert s.robots["a"].calibrations == 1 and s.robots["a"].last_calibrated_at == 6.0


def test_offline_frees_slot_and_blocks_robot():
    s = make(k=1)
    online(s, ["a", "b"])
    request(s, "a", 2.0, 0.0)
    request(s, "b", 1.0, 0.0)
    assert issued(step(s, 0.0)) == ["a"]
    s.observe({"kind": "offline", "t": 1.0, "robot": "a"})
    assert issued(step(s, 1.0)) == ["b"]
    request(s, "a", 2.0, 1.5)
    ack(s, "b-1", "done", 2.0)
    assert issued(step(s, 2.0)) == []  # a is offline
    online(s, ["a"], t=3.0)
    assert issued(step(s, 3.0)) == ["a"]


def test_calibration_timeout_frees_slot():
    s = make(calibration_timeout_s=10.0)
    online(s, ["a"])
    request(s, "a", 1.0, 0.0)
    step(s, 0.0)
    ack(s, "a-1", "accepted", 0.0)
    (d,) = step(s, 10.5)
    assert d.kind == "timeout" and not s.calibrating()


def test_operator_abort_frees_slot():
    s = make()
    online(s, ["a", "b"])
    request(s, "a", 1.0, 0.0)
    request(s, "b", 0.5, 0.0)
    step(s, 0.0)
    s.observe({"kind": "order", "t": 1.0, "robot": "a", "action": "abort"})
    ds = step(s, 1.0)
    assert [(d.cmd.robot_id, d.cmd.action) for d in ds] == [("a", "abort"), ("b", "recalibrate")]


def test_snapshot_round_trip_and_replay_are_identical():
    s = make(k=2, overlaps=[("a", "b")])
    log = []

    def ev(e):
        log.append(("event", e))
        s.observe(e)

    for r in "abc":
        ev({"kind": "online", "t": 0.0, "robot": r, "cell": "c1"})
    for r, sev in zip("abc", (1.0, 2.0, 3.0), strict=True):
        ev(
            {
                "kind": "request",
                "t": 0.0,
                "robot": r,
                "cell": "c1",
                "reason": "limit",
                "severity": sev,
            }
        )
    for d in s.tick(1.0):
        log.append(("decision", d))
        s.commit(d)
    ev({"kind": "ack", "t": 2.0, "cmd_id": "c-1", "status": "accepted"})
    ev({"kind": "offline", "t": 3.0, "robot": "c", "requeue": True})
    assert s.dropped == {"c": "c-1"} and "c" in s.requests
    snap = s.snapshot()
    assert Scheduler.from_snapshot(s.cfg, snap).snapshot() == snap
    r = Scheduler(s.cfg)
    for kind, x in log:
        r.observe(x) if kind == "event" else r.commit(x)
    assert r.snapshot() == snap


def test_resync_resends_with_same_id():
    s = make()
    online(s, ["a"])
    request(s, "a", 1.0, 0.0)
    step(s, 0.0)
    ack(s, "a-1", "accepted", 0.1)
    s.resync()
    assert step(s, 100.0) == []  # held until the robot is back: no attempt burnt, no expiry
    s.observe({"kind": "reachable", "t": 100.1, "robot": "a"})
    (d,) = step(s, 100.2)
    assert (d.kind, d.cmd.cmd_id, d.cmd.attempt) == ("resend", "a-1", 2)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_many_drift_at_once_constraints_hold(k):
    import random

    rnd = random.Random(k)
    robots = [f"r{i}" for i in range(12)]
    pairs = [(robots[i], robots[i + 1]) for i in range(11)]
    s = make(k=k, overlaps=pairs)
    online(s, robots)
    for r in robots:
        request(s, r, rnd.random(), 0.0)
    t, done = 0.0, 0
    while done < 12 and t < 100:
        step(s, t)
        cal = set(s.calibrating())
        assert len(cal) <= k
        assert not any(set(p) <= cal for p in pairs)
        for cid, inf in list(s.inflight.items()):
            if t - inf.sent_at >= rnd.uniform(0.5, 2.0):
                ack(s, cid, "done", t)
                done += 1
        t += 0.25
    assert done == 12


def test_a_retired_robot_takes_no_orders():
    s = make()
    online(s, ["a"])
    request(s, "a", 2.0, 0.0)
    for d in s.tick(0.0):
        s.commit(d)  # a has a command id: retired, not forgotten
    s.observe({"kind": "retire", "t": 1.0, "robot": "a"})
    s.observe({"kind": "order", "t": 1.1, "robot": "a", "action": "abort"})
    assert s.robots["a"].retired and s.orders == {}
