"""Contract test over the scenario registry: every file in scenarios/ loads and runs."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.experiments.runner import RunRequest, run_scenario

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "scenarios").glob("*.yaml"))


def test_there_are_scenarios():
    names = {p.stem for p in SCENARIOS}
    for required in (
        "quickstart",
        "static_point_ur5",
        "static_point_irb120",
        "workspace_grid_ur5",
        "workspace_grid_irb120",
        "dynamic_trajectory_ur5",
        "dynamic_trajectory_irb120",
        "burst_interference_ur5",
        "burst_interference_irb120",
        "sensor_noise",
        "component_wear",
        "payload_change",
        "sensor_dropout",
        "joint_fault",
        "multi_robot_cell",
    ):
        assert required in names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_a_few_iterations(path):
    doc = run_scenario(RunRequest(path, episodes=1, iterations=3))
    assert doc["episodes"]
    for ep in doc["episodes"]:
        for rb in ep["robots"]:
            trace = np.asarray(rb["trace_mm"])
            assert trace.shape == (4,)
            assert np.all(np.isfinite(trace))
            assert trace[0] > 0.3  # uncalibrated arms are off by a millimetre or more
