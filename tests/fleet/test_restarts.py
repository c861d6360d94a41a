"""Harsh restarts: the coordinator is SIGKILLed at random moments while robots keep drifting,
calibrating and acking, and restarted on the same journal. Nothing may be lost (every issued
command ends done), nothing executed unrecorded, nothing executed twice.

``FLEETCAL_KILLS`` sets the number of kills: 8 in ``make test`` (about 40 s), 20 in
``make restarts`` (about 90 s on the shared 2-core host).
"""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import time

import pytest
from fleet_procs import wait_for

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(600)]

KILLS = int(os.environ.get("FLEETCAL_KILLS", "8"))


def test_random_kills_lose_no_command(coordinator, sims):
    rng = random.Random(14)
    cells = {"c1": [f"a{i}" for i in range(4)], "c2": [f"b{i}" for i in range(4)]}
    robots = {
        r: {"drift_m_per_s": 1.5e-4 + 2e-5 * i} for ids in cells.values() for i, r in enumerate(ids)
    }
    coord = coordinator({"site": "kill", "scheduler": {"k_per_cell": 1, "ack_timeout_s": 0.3}})
    budget_s = 6.0 + KILLS * 3.5
    sim = sims(
        "fleet",
        {
            "endpoint": coord.endpoint,
            "site": "kill",
            "cells": cells,
            "robots": robots,
            "limit_m": 0.5e-3,
            "rate_hz": 20,
            "calib_s": 0.3,
            "duration_s": budget_s,
            "linger_s": 0.5,
        },
    )
    t_end = time.monotonic() + budget_s
    kills = 0
    while kills < KILLS and time.monotonic() < t_end - 8.0:
        time.sleep(rng.uniform(0.3, 1.5))
        coord.kill()
        kills += 1
        time.sleep(rng.uniform(0.0, 0.5))
        coord.start()
    # settle: the last commands finish while the coordinator stays up
    res = sim.result(timeout_s=budget_s + 60)
    time.sleep(0.5)
    assert coord.stop() == 0
    db = sqlite3.connect(coord.db)
    rows = db.execute(
        "SELECT cmd_id, robot, action, status, sends, issued_at FROM commands"
    ).fetchall()
    db.close()
    # the robots keep drifting to the end, so the coordinator may issue a command as they quit:
    # those (issued within 1 s of the robots' result file) had no one left to deliver it to
    robots_gone = sim.out.stat().st_mtime - 1.0
    at_end = [r[0] for r in rows if r[2] == "recalibrate" and r[5] >= robots_gone]
    recal = {
        cid: (robot, status)
        for cid, robot, action, status, _, issued in rows
        if action == "recalibrate" and issued < robots_gone
    }
    executed = res["executed"]
    delivered = {c["cmd_id"] for c in res["commands"]}
    dup = len(executed) - len(set(executed))
    status_of = {r[0]: r[3] for r in rows}
    unrecorded = [c for c in executed if status_of.get(c) != "done"]
    lost = [c for c, (_r, st) in recal.items() if st != "done" and c not in delivered]
    unfinished = [c for c, (_r, st) in recal.items() if st not in ("done", "rejected")]
    print(
        f"kills={kills} commands={len(recal)} executed={len(executed)} delivered={len(delivered)} "
        f"lost={len(lost)} unrecorded={len(unrecorded)} duplicates={dup} "
        f"unfinished={len(unfinished)} issued_as_robots_quit={len(at_end)} "
        f"max_sends={max((r[4] for r in rows), default=0)}"
    )
    assert kills >= min(KILLS, 10)
    assert len(recal) >= kills  # the fleet kept working through the restarts
    assert dup == 0
    assert lost == [], lost
    assert unrecorded == [], (unrecorded, recal)
    # only work still running when the robots stopped may be unfinished
    assert len(unfinished) <= len(robots), unfinished
    logs = [e for e in coord.logs() if e.get("level") == "error"]
    assert logs == []


def test_frozen_robot_is_offline_within_two_seconds(coordinator, sims):
    coord = coordinator({"site": "ice", "stale_after_s": 3.0})
    frozen = sims(
        "frozen",
        {
            "endpoint": coord.endpoint,
            "site": "ice",
            "cells": {"c1": ["ice"]},
            "rate_hz": 10,
            "duration_s": 30.0,
        },
    )
    wait_for(lambda: coord.status()["robots"].get("ice", {}).get("online"), 15, 0.1, "ice online")
    time.sleep(2.0)  # enough records for the coordinator to learn the robot's period
    t0 = time.time()
    frozen.signal(signal.SIGSTOP)
    try:
        wait_for(lambda: not coord.status()["robots"]["ice"]["online"], 6, 0.1, "ice offline")
    finally:
        frozen.signal(signal.SIGCONT)
        frozen.kill()
    (line,) = [e for e in coord.logs() if e["msg"] == "robot offline (stale)"]
    detected = line["t"] - t0  # the coordinator's own log time, not the status refresh
    print(f"SIGSTOP detection {detected:.2f} s (stale_after_s 3.0, 10 Hz telemetry)")
    assert detected <= 2.0
