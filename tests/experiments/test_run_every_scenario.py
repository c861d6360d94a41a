"""Contract test over the scenario registry: every file in scenarios/ loads and runs."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fleetcal
from fleetcal.experiments.runner import RunRequest, prepare, run_scenario

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))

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


def test_an_iterations_override_that_ends_before_a_disturbance_says_so(tmp_path):
    path = next(p for p in SCENARIOS if p.stem == "joint_fault")
    assert prepare(RunRequest(path, episodes=1, iterations=21)).warnings == []
    (line,) = prepare(RunRequest(path, episodes=1, iterations=5)).warnings
    assert "--iterations 5 ends before disturbances.0 (joint_fault) starts at iteration 20" in line
    with pytest.warns(UserWarning, match="does not include it"):
        fleetcal.run(path, episodes=1, iterations=2, calibrators=["lm"])
    proc = subprocess.run(
        [FLEETCAL, "run", str(path), "--episodes", "1", "--iterations", "2", "--calibrators",
         "lm", "--no-plots", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0 and "warning: --iterations 2 ends before" in proc.stderr


@pytest.mark.parametrize(
    ("tool", "says"),
    [("[0.0, 0.0, 0.05]", "lies on the flange axis"), ("[0.004, 0.0, 0.05]", "4.0 mm")],
)
def test_a_tool_point_near_the_flange_axis_is_warned_about(tmp_path, tool, says):
    """Turning joint 6 moves the measured point by its distance from the axis: on the axis
    that joint's offset cannot be calibrated; the shipped arms raise no warning."""
    root = Path(__file__).resolve().parents[2] / "scenarios"
    arm = (root / "robots" / "example_arm.yaml").read_text()
    lines = [
        f"tool_point_m: {tool}" if ln.startswith("tool_point_m:") else ln for ln in arm.splitlines()
    ]
    (tmp_path / "arm.yaml").write_text("\n".join(lines) + "\n")
    text = (root / "custom_robot.yaml").read_text().replace("robots/example_arm.yaml", "arm.yaml")
    (tmp_path / "cell.yaml").write_text(text)
    (line,) = prepare(RunRequest(tmp_path / "cell.yaml", episodes=1, iterations=2)).warnings
    assert line.startswith("robot 'r0' (arm.yaml): tool_point_m") and says in line
    shipped = [
        p for p in SCENARIOS if p.stem in ("quickstart", "custom_robot", "static_point_irb120")
    ]
    assert all(prepare(RunRequest(p, episodes=1, iterations=60)).warnings == [] for p in shipped)
