"""The coordinator and robots in separate processes over real zenoh sessions on 127.0.0.1."""

from __future__ import annotations

import json
import signal
import time
import urllib.request

import pytest
from fleet_procs import free_port, wait_for

pytestmark = [pytest.mark.network, pytest.mark.timeout(90)]

LIMIT = 0.5e-3


def sim_spec(coord, cells, robots=None, **kw):
    return {
        "endpoint": coord.endpoint,
        "site": coord.site,
        "cells": cells,
        "robots": robots or {},
        "limit_m": LIMIT,
        "rate_hz": 20,
        **kw,
    }


def test_drift_past_limit_is_ordered_to_recalibrate_and_acks(coordinator, sims):
    coord = coordinator({"site": "s1"})
    sim = sims(
        "cell",
        sim_spec(
            coord,
            {"c1": ["r1", "r2", "r3"]},
            robots={"r1": {"step_at_s": 1.0, "step_m": 0.8e-3}},
            duration_s=20.0,
            calib_s=0.3,
            batch=False,
            until_calibrated=True,
            linger_s=0.3,
        ),
    )
    res = sim.result()
    recal = [c for c in res["commands"] if c["action"] == "recalibrate"]
    assert [(c["robot"], c["cmd_id"], c["reason"]) for c in recal] == [("r1", "r1-1", "limit")]
    assert res["calibrations"] == {"r1": 1}
    assert res["latencies_s"][0] < 0.5
    # the status snapshot refreshes every 0.5 s
    st = wait_for(
        lambda: (s := coord.status())["robots"]["r1"]["calibrations"] == 1 and s,
        5,
        0.2,
        "coordinator saw the done ack",
    )
    assert st["counters"]["acks_accepted"] == 1 and st["counters"]["acks_done"] == 1
    with urllib.request.urlopen(f"http://127.0.0.1:{coord.http_port}/metrics", timeout=5) as r:
        text = r.read().decode()
    assert "fleetcal_records_ingested_total" in text and "fleetcal_robots_known 3" in text
    with urllib.request.urlopen(f"http://127.0.0.1:{coord.http_port}/", timeout=5) as r:
        assert "dashboard.js" in r.read().decode()  # the page fills itself from /status.json
    with urllib.request.urlopen(f"http://127.0.0.1:{coord.http_port}/status.json", timeout=5) as r:
        assert "r1" in json.loads(r.read())["robots"]
    assert coord.stop() == 0
    msgs = [e["msg"] for e in coord.logs()]
    assert "command sent" in msgs and msgs[-1] == "coordinator stopped"


def test_constraints_hold_when_many_robots_drift_at_once(coordinator, sims):
    cells = {f"c{c}": [f"c{c}r{i}" for i in range(6)] for c in range(2)}
    overlaps = [[ids[i], ids[i + 1]] for ids in cells.values() for i in range(5)]
    coord = coordinator({"site": "s2", "overlaps": overlaps, "scheduler": {"k_per_cell": 2}})
    robots = {r: {"step_at_s": 0.5, "step_m": 1e-3} for ids in cells.values() for r in ids}
    sim = sims(
        "fleet",
        sim_spec(
            coord,
            cells,
            robots,
            duration_s=30.0,
            calib_s=0.4,
            overlaps=overlaps,
            until_calibrated=True,
        ),
    )
    res = sim.result()
    assert max(res["max_concurrent"].values()) <= 2
    assert res["overlap_violations"] == 0
    assert res["calibrations"] == dict.fromkeys(robots, 1)
    time.sleep(0.6)  # one status refresh
    assert coord.status()["counters"].get("constraint_violations", 0) == 0


def test_killed_and_frozen_robots_are_detected_offline(coordinator, sims):
    coord = coordinator({"site": "s3", "stale_after_s": 1.0, "scheduler": {"k_per_cell": 1}})
    # the robot that dies holds the cell's only slot; the waiting one must get it
    dying = sims(
        "dying",
        sim_spec(
            coord,
            {"c1": ["dead"]},
            {"dead": {"step_at_s": 0.3, "step_m": 1e-3}},
            duration_s=30.0,
            calib_s=60.0,
        ),
    )
    frozen = sims("frozen", sim_spec(coord, {"c2": ["ice"]}, duration_s=30.0))
    wait_for(lambda: coord.status()["robots"].get("dead", {}).get("slot"), 10, 0.2, "slot")
    waiting = sims(
        "waiting",
        sim_spec(
            coord,
            {"c1": ["next"]},
            {"next": {"step_at_s": 0.2, "step_m": 1e-3}},
            duration_s=20.0,
            calib_s=0.2,
            until_calibrated=True,
        ),
    )
    time.sleep(1.5)
    assert not coord.status()["robots"].get("next", {}).get("calibrations")
    t_kill = time.monotonic()
    dying.kill()  # SIGKILL: its liveliness token disappears with its session
    wait_for(lambda: not coord.status()["robots"]["dead"]["online"], 5, 0.1, "dead offline")
    assert time.monotonic() - t_kill < 3.0
    frozen.signal(signal.SIGSTOP)  # a frozen process keeps its token: only staleness tells
    try:
        wait_for(lambda: not coord.status()["robots"]["ice"]["online"], 6, 0.2, "ice offline")
    finally:
        frozen.signal(signal.SIGCONT)
        frozen.kill()
    res = waiting.result()
    assert res["calibrations"] == {"next": 1}
    time.sleep(0.6)
    st = coord.status()
    assert st["counters"]["offline_liveliness"] >= 1 and st["counters"]["offline_stale"] >= 1


def test_sigkill_and_restart_loses_nothing_duplicates_nothing(coordinator, sims):
    cells = {"c1": [f"a{i}" for i in range(4)], "c2": [f"b{i}" for i in range(4)]}
    robots = {
        r: {"step_at_s": 0.5 + 0.6 * i, "step_m": 1e-3}
        for ids in cells.values()
        for i, r in enumerate(ids)
    }
    coord = coordinator({"site": "s4", "scheduler": {"k_per_cell": 1, "ack_timeout_s": 0.3}})
    sim = sims(
        "fleet",
        sim_spec(
            coord, cells, robots, duration_s=40.0, calib_s=0.8, linger_s=1.0, until_calibrated=True
        ),
    )
    wait_for(lambda: coord.status()["counters"].get("acks_accepted", 0) >= 2, 10, 0.1, "work")
    coord.kill()  # SIGKILL mid-flight: commands in flight, acks about to arrive
    time.sleep(0.8)  # robots keep running; their 'done' acks go nowhere meanwhile
    coord.start()  # same journal, same endpoint
    res = sim.result()
    st = wait_for(lambda: (s := coord.status()) and not s["inflight"] and s, 8, 0.2, "settled")
    assert st["counters"]["restored_entries"] > 0
    recal = {}
    for c in res["commands"]:
        if c["action"] == "recalibrate":
            recal.setdefault(c["robot"], set()).add(c["cmd_id"])
    assert set(recal) == set(robots)  # nothing lost: every drifting robot was ordered
    assert all(len(ids) == 1 for ids in recal.values()), recal  # one command id each
    assert res["calibrations"] == dict.fromkeys(robots, 1)  # and acted on once
    assert all(v["calibrations"] == 1 for v in st["robots"].values()), (
        {r: v["calibrations"] for r, v in st["robots"].items()},
        st["counters"],
        res,
    )
    assert not st["inflight"] and not st["requests"]


def test_malformed_and_hostile_telemetry_is_counted_and_survived(coordinator, sims):
    from fleetcal.fleet import codec, keys
    from fleetcal.fleet.transport import Transport, make_config

    coord = coordinator({"site": "s5"})
    good = json.loads(
        codec.encode_telemetry(
            codec.Telemetry(
                robot_id="r1",
                sim_time_s=1.0,
                seq=1,
                error_ewma_m=1e-4,
                residual_rms_m=1e-4,
                temperature_k=295.0,
                payload_kg=0.0,
                cell="c1",
            )
        )
    )
    junk = [
        (keys.telemetry("s5", "c1", "r1"), b"\x00\xff garbage"),
        (keys.telemetry("s5", "c1", "r1"), b"{" * 5000),
        (keys.telemetry("s5", "c1", "r1"), json.dumps({**good, "error_ewma_m": 1e9}).encode()),
        (keys.telemetry("s5", "c1", "r1"), json.dumps({**good, "robot_id": "r2"}).encode()),
        (keys.telemetry("s5", "c1", "r1"), json.dumps({**good, "schema": "x/9"}).encode()),
        (keys.cell_telemetry("s5", "c1"), b"[" * (2 << 20)),
        (keys.cell_telemetry("s5", "c9"), codec.encode_batch("c1", [])),
        (keys.ack("s5", "c1", "r1"), b"null"),
    ]
    with Transport(make_config(listen=[], connect=[coord.endpoint])) as t:
        time.sleep(0.5)
        for key, payload in junk * 3:
            t.put(key, payload, command=True)  # BLOCK: make sure every one is delivered
        t.put(
            keys.cell_telemetry("s5", "c1"),
            json.dumps(
                {
                    "schema": codec.SCHEMA_BATCH,
                    "cell": "c1",
                    "records": [good, {**good, "seq": -5}, {**good, "state": "party"}, 7],
                }
            ).encode(),
            command=True,
        )
        wait_for(
            lambda: coord.status()["counters"].get("rejected_ack_malformed", 0) >= 3,
            5,
            0.1,
            "junk processed",
        )
    c = coord.status()["counters"]
    assert c["rejected_malformed"] == 3 + 1 and c["rejected_oversized"] == 6
    assert c["rejected_range"] == 3 + 2 and c["rejected_identity"] == 6
    assert c["rejected_schema"] == 3 and c.get("internal_errors", 0) == 0
    # still healthy: a real robot drifting past its limit is served
    sim = sims(
        "after",
        sim_spec(
            coord,
            {"c1": ["r3"]},
            {"r3": {"step_at_s": 0.5, "step_m": 1e-3}},
            duration_s=20.0,
            calib_s=0.2,
            until_calibrated=True,
        ),
    )
    assert sim.result()["calibrations"] == {"r3": 1}


def test_router_mode_with_client_robots(coordinator, sims):
    coord = coordinator({"site": "s6"}, router=True)
    sim = sims(
        "clients",
        sim_spec(
            coord,
            {"c1": ["r1"]},
            {"r1": {"step_at_s": 0.5, "step_m": 1e-3}},
            duration_s=20.0,
            calib_s=0.2,
            mode="client",
            until_calibrated=True,
        ),
    )
    assert sim.result()["calibrations"] == {"r1": 1}


def test_free_port_is_loopback():
    assert 0 < free_port() < 65536
