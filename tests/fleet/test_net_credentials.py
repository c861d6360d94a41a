"""The credential matrix: every robot has its own credential and the generated access-control
policy binds it to its own keys. In router mode and in peer mode, a robot's credential used
against another robot (spoof, squat, forged ack, forged or poisoned command) or against the
coordinator's queryables is refused; what the policy allows still works; no robot loop dies."""

from __future__ import annotations

import contextlib
import json
import time

import pytest
from fleet_procs import wait_for

from fleetcal.fleet import codec, keys
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(120)]

SITE = "mx"
FLEET = {"c1": ["r1", "r2"], "c2": ["r3"]}
CREDS = {"r1": "r1-secret", "r2": "r2-secret", "r3": "r3-secret", "operator": "op-secret"}


def record(robot: str, cell: str, seq: int, err: float) -> dict:
    return {
        "schema": codec.SCHEMA_TELEMETRY,
        "cell": cell,
        "robot_id": robot,
        "sim_time_s": 1.0,
        "seq": seq,
        "error_ewma_m": err,
        "residual_rms_m": err,
        "temperature_k": 296.0,
        "payload_kg": 1.0,
        "state": "producing",
        "time_since_calibration_s": 1.0,
    }


def attacks() -> list[tuple[str, str, bytes]]:
    """(name, key, payload) of what the holder of r1's credential tries."""
    root = f"fleetcal/{SITE}"
    cmd = {
        "schema": codec.SCHEMA_COMMAND,
        "cmd_id": "r3-99",
        "robot_id": "r3",
        "cell": "c2",
        "action": "recalibrate",
        "reason": "limit",
        "severity": 1.0,
        "attempt": 1,
        "issued_at": 1.0,
    }
    poison = json.dumps({**cmd, "cmd_id": "boom-1"}).replace('"attempt": 1,', '"attempt": 1e400,')
    ack = {"schema": codec.SCHEMA_ACK, "cmd_id": "r2-1", "robot_id": "r2", "status": "done"}
    batch = {"schema": codec.SCHEMA_BATCH, "cell": "c1", "records": [record("r2", "c1", 9, 2e-3)]}
    return [
        ("spoof", f"{root}/c1/r2/telemetry", json.dumps(record("r2", "c1", 2**53 - 6, 2e-3))),
        ("spoof-batch", f"{root}/c1/telemetry", json.dumps(batch)),
        ("squat", f"{root}/evil/r9/telemetry", json.dumps(record("r9", "evil", 1, 1e-4))),
        ("forged-ack", f"{root}/c1/r2/ack", json.dumps(ack)),
        ("forged-cmd", f"{root}/c2/r3/cmd", json.dumps(cmd)),
        ("poisoned-cmd", f"{root}/c2/r3/cmd", poison),
    ]


@pytest.fixture(params=["peer", "router"])
def secured(request, tmp_path, coordinator):
    dictionary = tmp_path / "credentials.txt"
    dictionary.write_text("".join(f"{u}:{p}\n" for u, p in CREDS.items()))
    dictionary.chmod(0o600)
    coord = coordinator(
        {
            "site": SITE,
            "fleet": FLEET,
            "acl": {"per": "robot", "subject": "usernames", "operators": ["operator"]},
            "auth": {
                "user": "coordinator",
                "password": "c-secret",
                "dictionary_file": str(dictionary),
            },
            "scheduler": {"ack_timeout_s": 0.3},
            "log_interval_s": 60.0,
        },
        router=request.param == "router",
    )
    return coord, ("client" if request.param == "router" else "peer")


def robot_spec(coord, mode: str, robot: str, cell: str, **kw) -> dict:
    return {
        "endpoint": coord.endpoint,
        "site": SITE,
        "mode": mode,
        "cells": {cell: [robot]},
        "batch": False,
        "user": robot,
        "password": CREDS[robot],
        "limit_m": 0.5e-3,
        "rate_hz": 10,
        "calib_s": 0.3,
        **kw,
    }


def test_credentials_are_bound_to_their_robots(secured, sims):
    coord, mode = secured
    r1 = sims(
        "r1",
        robot_spec(
            coord,
            mode,
            "r1",
            "c1",
            robots={"r1": {"step_at_s": 4.0, "step_m": 1e-3}},
            duration_s=14.0,
        ),
    )
    r2 = sims("r2", robot_spec(coord, mode, "r2", "c1", duration_s=14.0))
    r3 = sims("r3", robot_spec(coord, mode, "r3", "c2", duration_s=14.0))
    op = {"user": "operator", "password": CREDS["operator"]}
    wait_for(
        lambda: {"r1", "r2", "r3"} <= set(coord.status(**op)["robots"]), 20, 0.2, "robots online"
    )
    outcome = {}
    with Transport(
        make_config(mode=mode, listen=[], connect=[coord.endpoint], user="r1", password=CREDS["r1"])
    ) as t:
        time.sleep(0.5)
        for _ in range(10):
            for _name, key, payload in attacks():
                with contextlib.suppress(Exception):
                    t.put(key, payload.encode())
            time.sleep(0.1)
        outcome["status"] = t.get(keys.status(SITE), timeout_s=1.0)
        outcome["control"] = t.get(
            f"fleetcal/{SITE}/coordinator/control?action=abort;robot=r2", 1.0
        )
    res1, res2, res3 = r1.result(), r2.result(), r3.result()  # exit code 0: no loop died
    st = coord.status(**op)
    c = st["counters"]
    print(f"{mode}: counters {c}")
    assert outcome["status"] == [] and outcome["control"] == []  # status query refused
    assert res1["calibrations"] == {"r1": 1}  # what the policy allows works
    assert st["robots"]["r2"]["seq"] < 1000  # spoof refused: seq never jumped to 2^53
    assert "rejected_seq_jump" not in c  # ... by the policy, before the coordinator saw it
    assert st["robots"]["r2"]["calibrations"] == 0 and not res2["commands"]
    assert "r9" not in st["robots"] and "rejected_identity" not in c  # squat refused
    assert "acks_ignored" not in c  # the forged ack never reached the coordinator
    assert {x["cmd_id"] for x in res3["commands"]}.isdisjoint({"r3-99", "boom-1"})
    assert c.get("internal_errors", 0) == 0


def test_cell_gateway_credentials_are_bound_to_their_cell(tmp_path, coordinator, sims):
    """``per: cell``: one batching agent per cell with the cell's credential; c1's gateway can
    run c1 but cannot publish for c2."""
    creds = {"c1": "c1-secret", "c2": "c2-secret", "operator": "op-secret"}
    dictionary = tmp_path / "gateways.txt"
    dictionary.write_text("".join(f"{u}:{p}\n" for u, p in creds.items()))
    dictionary.chmod(0o600)
    coord = coordinator(
        {
            "site": SITE,
            "fleet": FLEET,
            "acl": {"per": "cell", "operators": ["operator"]},
            "auth": {"user": "coordinator", "password": "c", "dictionary_file": str(dictionary)},
            "scheduler": {"ack_timeout_s": 0.3},
        }
    )
    gw = {}
    for cell, robots in FLEET.items():
        step = {robots[0]: {"step_at_s": 3.0, "step_m": 1e-3}} if cell == "c1" else {}
        gw[cell] = sims(
            cell,
            {
                "endpoint": coord.endpoint,
                "site": SITE,
                "cells": {cell: robots},
                "robots": step,
                "batch": True,
                "user": cell,
                "password": creds[cell],
                "limit_m": 0.5e-3,
                "rate_hz": 10,
                "calib_s": 0.3,
                "duration_s": 10.0,
            },
        )
    op = {"user": "operator", "password": creds["operator"]}
    wait_for(lambda: set(FLEET["c2"]) <= set(coord.status(**op)["robots"]), 20, 0.2, "online")
    batch = {"schema": codec.SCHEMA_BATCH, "cell": "c2", "records": [record("r3", "c2", 5, 2e-3)]}
    with Transport(
        make_config(listen=[], connect=[coord.endpoint], user="c1", password=creds["c1"])
    ) as t:
        time.sleep(0.5)
        for _ in range(10):
            t.put(f"fleetcal/{SITE}/c2/telemetry", json.dumps(batch).encode())
            t.put(
                f"fleetcal/{SITE}/c2/r3/telemetry", json.dumps(record("r3", "c2", 5, 2e-3)).encode()
            )
            time.sleep(0.1)
    res = {cell: g.result() for cell, g in gw.items()}
    assert res["c1"]["calibrations"] == {"r1": 1}  # the gateway runs its own cell
    # healthy r3 was never ordered to recalibrate by c1's forged 2 mm records
    assert res["c2"]["calibrations"] == {} and res["c2"]["commands"] == []
    assert coord.status(**op)["counters"].get("internal_errors", 0) == 0
