"""A robot's agent survives any payload on its command key: poisoned commands are counted and
dropped, good ones still come through once."""

from __future__ import annotations

import json

import pytest

from fleetcal.fleet import codec
from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]


def test_poisoned_commands_never_stop_the_agent():
    good = {
        "schema": codec.SCHEMA_COMMAND,
        "cmd_id": "r3-1",
        "robot_id": "r3",
        "cell": "c3",
        "action": "recalibrate",
        "reason": "limit",
        "severity": 1.0,
        "attempt": 1,
        "issued_at": 1.0,
    }
    poison = [
        json.dumps({**good, "cmd_id": "boom-1"}).replace('"attempt": 1,', '"attempt": 1e400,'),
        json.dumps({**good, "attempt": "1"}),
        json.dumps({**good, "severity": [1e308]}),
        "[" * 3000,
        "\udcff".encode("utf-8", "surrogatepass"),
        json.dumps({**good, "issued_at": 10**400}),
    ]
    with Transport(make_config(listen=[], connect=[])) as t:
        agent = RobotTelemetryAgent(site="s", cell="c3", robot_ids=["r3"], transport=t)
        for p in poison:
            agent._inbox.append((0.0, p.encode() if isinstance(p, str) else p))
        agent._inbox.append((0.0, json.dumps(good).encode()))
        cmds = agent.poll_commands()
        assert [c.cmd_id for c in cmds] == ["r3-1"]
        assert agent.counters["bad_commands"] == len(poison)
        agent.close()
