"""A robot agent whose session reaches nobody (a wrong password: the coordinator refuses the
handshake, and zenoh keeps retrying without a word) warns once instead of publishing into
the void in silence; one with the right password does not."""

from __future__ import annotations

import logging
import subprocess
import sys
import time

import pytest

from fleetcal.fleet import agent as agent_module
from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.codec import Telemetry

pytestmark = [pytest.mark.network, pytest.mark.timeout(90)]


def _publish_for(agent: RobotTelemetryAgent, seconds: float) -> None:
    end, seq = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        agent.publish([Telemetry("r1", float(seq), seq, 1e-4, 1e-4, 296.0, 0.0)])
        seq += 1
        time.sleep(0.05)


def test_a_wrong_password_is_reported_once(tmp_path, coordinator, caplog, monkeypatch):
    dictionary = tmp_path / "credentials.txt"
    dictionary.write_text("r1:right\n")
    c = coordinator(
        {
            "site": "nr",
            "auth": {"user": "coord", "password": "c", "dictionary_file": str(dictionary)},
        }
    )
    monkeypatch.setattr(agent_module, "NO_ROUTE_WARN_S", 1.0)
    caplog.set_level(logging.WARNING, logger="fleetcal.fleet.agent")
    for password, warned in (("wrong", True), ("right", False)):
        caplog.clear()
        with RobotTelemetryAgent(
            c.endpoint, "nr", "c1", ["r1"], user="r1", password=password
        ) as agent:
            _publish_for(agent, 2.0)
            assert agent.coordinator_online is not warned
        lines = [r.getMessage() for r in caplog.records]
        assert len(lines) == int(warned), lines
        if warned:
            assert f"no session reached at {c.endpoint}" in lines[0]
            assert "wrong user/password" in lines[0]


def test_a_coordinator_that_dies_after_the_session_reached_it_is_no_wrong_password(
    coordinator, caplog, monkeypatch
):
    c = coordinator({"site": "gone"})
    monkeypatch.setattr(agent_module, "NO_ROUTE_WARN_S", 1.5)
    caplog.set_level(logging.WARNING, logger="fleetcal.fleet.agent")
    with RobotTelemetryAgent(c.endpoint, "gone", "c1", ["r1"]) as agent:
        _publish_for(agent, 0.7)
        assert agent.coordinator_online
        c.kill()  # SIGKILL, before the agent's route check
        _publish_for(agent, 1.5)
        assert not agent.coordinator_online and agent.coordinator_outages == 1
    assert not [r.getMessage() for r in caplog.records if "no session reached" in r.getMessage()]


def test_status_json_into_a_closed_pipe_exits_quietly(coordinator):
    """``| head -1`` and the like: the reader is gone before the table is written."""
    c = coordinator({"site": "pipe"})
    cmd = f"{sys.executable} -m fleetcal status --connect {c.endpoint} --json | true"
    proc = subprocess.run(
        ["bash", "-o", "pipefail", "-c", cmd], capture_output=True, text=True, timeout=60
    )
    assert proc.stderr == "" and proc.returncode == 0, proc.stderr
