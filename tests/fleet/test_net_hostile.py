"""Hostile publishers against a running coordinator: every input is a counted rejection with a
reason (never an internal error), each reason is logged with its key at most once per
interval, and a real robot keeps being served."""

from __future__ import annotations

import contextlib
import json
import time

import pytest
from fleet_procs import wait_for

from fleetcal.fleet import codec
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.timeout(90)]


def record(robot="r1", cell="c1", **kw) -> dict:
    d = {
        "schema": codec.SCHEMA_TELEMETRY,
        "cell": cell,
        "robot_id": robot,
        "sim_time_s": 1.0,
        "seq": 1,
        "error_ewma_m": 1e-4,
        "residual_rms_m": 1e-4,
        "temperature_k": 296.0,
        "payload_kg": 0.0,
        "state": "producing",
        "time_since_calibration_s": 1.0,
    }
    d.update(kw)
    return d


def hostile(site: str) -> list[tuple[str, bytes]]:
    """(key, payload) pairs of the attack run's classes."""
    ok = json.dumps(record()).encode()
    out = [
        (f"fleetcal/{site}/**/telemetry", ok),
        (f"fleetcal/{site}/*/r1/telemetry", ok),
        (f"fleetcal/{site}/c1/*/telemetry", ok),
        ("fleetcal/**", ok),
        ("**", ok),
        (f"fleetcal/{site}/c1/r1/telemetry", b"[" * 1000 + b"]" * 1000),
        (f"fleetcal/{site}/c1/telemetry", b"[" * 5000 + b"]" * 5000),
        (
            f"fleetcal/{site}/c1/r1/telemetry",
            ok.replace(b'"sim_time_s": 1.0', b'"sim_time_s": 1' + b"0" * 400),
        ),
        (f"fleetcal/{site}/c1/r1/telemetry", ok.replace(b'"seq": 1', b'"seq": 1e400')),
        (f"fleetcal/{site}/c1/r1/ack", b'{"schema":"fleetcal.ack/1","cmd_id":7}'),
        (f"fleetcal/{site}/c1/r1/telemetry", b"\xff" * 100),
    ]
    for cell in ["coordinator", "cmd", "\u00fc", "%2e%2e", "x" * 1000]:
        rec = json.dumps(record(robot="h1", cell=cell)).encode()
        out.append((f"fleetcal/{site}/{cell}/h1/telemetry", rec))
        batch = {"schema": codec.SCHEMA_BATCH, "cell": cell, "records": [record(robot="h2")]}
        out.append((f"fleetcal/{site}/{cell}/telemetry", json.dumps(batch).encode()))
    return out


def test_hostile_keys_and_payloads_are_counted_rejections(coordinator, sims):
    coord = coordinator({"site": "hx", "log_interval_s": 60.0})
    robot = sims(
        "robot",
        {
            "endpoint": coord.endpoint,
            "site": "hx",
            "cells": {"c1": ["r1"]},
            "robots": {"r1": {"step_at_s": 2.5, "step_m": 1e-3}},
            "limit_m": 0.5e-3,
            "duration_s": 25.0,
            "until_calibrated": True,
            "calib_s": 0.2,
        },
    )
    attack = hostile("hx")
    with Transport(make_config(listen=[], connect=[coord.endpoint])) as t:
        time.sleep(0.5)
        for _round in range(20):
            for key, payload in attack:
                with contextlib.suppress(Exception):  # zenoh may refuse a key locally
                    t.put(key, payload)
            time.sleep(0.05)
    res = robot.result()
    assert res["calibrations"] == {"r1": 1}  # the real robot was served throughout
    st = wait_for(
        lambda: (s := coord.status())["counters"].get("rejected_key", 0) > 0 and s,
        5,
        0.2,
        "key rejections",
    )
    counters = st["counters"]
    rejected = {k: v for k, v in counters.items() if k.startswith("rejected_")}
    print(f"sent {20 * len(attack)} hostile samples in {len(attack)} classes: {rejected}")
    assert counters.get("internal_errors", 0) == 0
    assert not any(k.startswith("side_errors") for k in counters), counters
    for reason in ("key", "malformed", "range"):
        assert counters.get(f"rejected_{reason}", 0) > 0, (reason, counters)
    names = set(st["robots"])
    assert names == {"r1"}, names  # nothing with a hostile cell or robot reached the registry
    assert coord.stop() == 0
    lines = [e for e in coord.logs() if e["msg"] == "input rejected"]
    reasons = [e["reason"] for e in lines]
    assert len(reasons) == len(set(reasons))  # one line per reason in the interval
    assert all(e["key"] and len(e["key"]) < 200 for e in lines)
    assert not [e for e in coord.logs() if e.get("level") == "error"]
