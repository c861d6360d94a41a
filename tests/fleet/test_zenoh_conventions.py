"""Zenoh conventions a non-fleetcal client relies on: every payload says application/json, and
the status reply comes back on the concrete status key even for a wildcard query."""

from __future__ import annotations

import json
import time

import pytest
import zenoh
from fleet_procs import wait_for

from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]


def test_payload_encodings_and_concrete_status_key(coordinator):
    coord = coordinator({"site": "zc", "triggers": {"limit_mm": 0.1}})
    seen: list[tuple[str, str]] = []
    with Transport(make_config(listen=[], connect=[coord.endpoint])) as spy:
        spy.session.declare_subscriber(
            "fleetcal/zc/**", lambda s: seen.append((str(s.key_expr), str(s.encoding)))
        )
        # the agent shares the spy's session: its own puts reach the spy's subscriber locally
        agent = RobotTelemetryAgent(site="zc", cell="c1", robot_ids=["r1"], transport=spy)
        try:
            rec = {
                "robot_id": "r1",
                "sim_time_s": 1.0,
                "error_ewma_m": 1e-3,  # over the 0.1 mm limit: the coordinator sends a command
                "residual_rms_m": 1e-4,
                "temperature_k": 296.0,
                "payload_kg": 0.0,
                "state": "producing",
                "time_since_calibration_s": 10.0,
            }

            def commanded() -> list:
                agent.publish([{**rec, "sim_time_s": time.time()}])
                return agent.poll_commands()

            cmds = wait_for(commanded, 15, 0.2, "a recalibrate command")
            agent.ack(cmds[0], "accepted")
            wait_for(
                lambda: any(k.endswith("/ack") for k, _ in seen), 5, 0.1, f"the ack {seen[-5:]}"
            )
            replies = list(spy.session.get("fleetcal/zc/*/status", timeout=2.0))
        finally:
            agent.close()
    kinds = {k.rsplit("/", 1)[-1] for k, _ in seen}
    assert {"telemetry", "cmd", "ack"} <= kinds, seen
    assert {enc for _, enc in seen} == {"application/json"}, seen
    ok = [r.ok for r in replies if r.ok is not None]
    assert [str(s.key_expr) for s in ok] == ["fleetcal/zc/coordinator/status"]
    assert str(ok[0].encoding) == "application/json"
    assert json.loads(ok[0].payload.to_bytes())["schema"] == "fleetcal.status/1"
    assert isinstance(zenoh.Encoding.APPLICATION_JSON, zenoh.Encoding)
