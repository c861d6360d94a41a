"""A telemetry run continues the seq numbers its coordinator last saw, and a robot that a
restarted coordinator has not heard from yet (seq null in its status) is no number to add 1 to."""

import json
from types import SimpleNamespace

from fleetcal.experiments.telemetry_observer import TelemetryObserver


def _continued(robots: dict, start: int = 0) -> int:
    obs = SimpleNamespace(robot_ids=["r0", "r1"], seq=start)
    TelemetryObserver._continue_sequence(obs, json.dumps({"robots": robots}).encode())
    return obs.seq


def test_the_sequence_continues_past_the_last_seen_and_skips_unknown_ones():
    assert _continued({"r0": {"seq": 4}, "r1": {"seq": 9}}) == 10
    assert _continued({"r0": {"seq": None}, "r1": {"seq": 9}}) == 10
    assert _continued({"r0": {"seq": None}, "r1": {"seq": None}}, start=3) == 3
    assert _continued({}, start=3) == 3
