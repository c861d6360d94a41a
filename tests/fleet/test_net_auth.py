"""zenoh usrpwd authentication and access control in front of the coordinator (loopback)."""

from __future__ import annotations

import time

import pytest

from fleetcal.fleet import keys
from fleetcal.fleet.transport import Transport, make_config

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]


@pytest.fixture
def secured(tmp_path, coordinator):
    dictionary = tmp_path / "credentials.txt"
    dictionary.write_text("robot:robot-secret\noperator:operator-secret\n")
    dictionary.chmod(0o600)
    return coordinator(
        {
            "site": "sec",
            "auth": {
                "user": "coordinator",
                "password": "coord-secret",
                "dictionary_file": str(dictionary),
            },
            "access_control": {
                "enabled": True,
                "default_permission": "allow",
                "rules": [
                    {
                        "id": "robots-no-control",
                        "permission": "deny",
                        "flows": ["ingress"],
                        "messages": ["query"],
                        "key_exprs": ["fleetcal/*/coordinator/control"],
                    }
                ],
                "subjects": [{"id": "robots", "usernames": ["robot"]}],
                "policies": [{"rules": ["robots-no-control"], "subjects": ["robots"]}],
            },
        }
    )


def test_client_without_credentials_is_refused(secured, sims):
    for auth in ({}, {"user": "robot", "password": "wrong"}):
        with Transport(make_config(listen=[], connect=[secured.endpoint], **auth)) as t:
            time.sleep(0.5)
            assert t.peers() == []  # the handshake was refused
            assert t.get(keys.status("sec"), timeout_s=0.5) == []
    intruder = sims(
        "intruder",
        {
            "endpoint": secured.endpoint,
            "site": "sec",
            "cells": {"c1": ["x1"]},
            "robots": {"x1": {"step_at_s": 0.2, "step_m": 1e-3}},
            "duration_s": 1.5,
        },
    )
    res = intruder.result()
    assert res["published"] > 0 and res["commands"] == []
    assert "x1" not in secured.status(user="operator", password="operator-secret")["robots"]


def test_robot_with_credentials_is_served_but_cannot_give_orders(secured, sims):
    robot = sims(
        "robot",
        {
            "endpoint": secured.endpoint,
            "site": "sec",
            "cells": {"c1": ["r1"]},
            "robots": {"r1": {"step_at_s": 0.3, "step_m": 1e-3}},
            "duration_s": 20.0,
            "until_calibrated": True,
            "calib_s": 0.2,
            "user": "robot",
            "password": "robot-secret",
        },
    )
    assert robot.result()["calibrations"] == {"r1": 1}
    control = f"{keys.ROOT}/sec/coordinator/control?action=abort;robot=r1"
    creds = {"robot": "robot-secret", "operator": "operator-secret"}
    answers = {}
    for user, pw in creds.items():
        with Transport(
            make_config(listen=[], connect=[secured.endpoint], user=user, password=pw)
        ) as t:
            time.sleep(0.5)
            answers[user] = t.get(control, timeout_s=1.0)
    assert answers["robot"] == []  # denied by the access-control policy
    assert b'"ok": true' in answers["operator"][0]
