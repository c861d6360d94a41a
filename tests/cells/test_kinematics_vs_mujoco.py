"""The estimator's numpy FK and MuJoCo's compiled twin agree to 1e-9 m; the analytic
identification Jacobian agrees with finite differences."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.kinematics import ArmGeometry, identification_jacobian, tool_positions
from fleetcal.cells.robot import load_robot
from fleetcal.cells.twin_model import TwinModel

EXAMPLE = Path(__file__).resolve().parents[2] / "scenarios" / "robots" / "example_arm.yaml"
ROBOTS = ["ur5", "irb120", str(EXAMPLE)]


def _random_q(rb, n, rng):
    lo, hi = np.maximum(rb.lower, -np.pi), np.minimum(rb.upper, np.pi)
    return rng.uniform(lo, hi, (n, 6))


@pytest.mark.parametrize("model", ROBOTS)
@pytest.mark.parametrize("perturbed", [False, True])
def test_fk_equals_mujoco_site_over_1000_configurations(model, perturbed):
    rng = np.random.default_rng(5)
    rb = load_robot(model)
    geom = ArmGeometry.mounted(rb, (0.3, -0.2, 0.1), (2.0, -1.0, 35.0))
    x = rng.normal(0, 1e-3, 39) if perturbed else np.zeros(39)
    slots = 100
    twin = TwinModel([geom], slots)
    twin.set_geometry(0, x)
    worst = 0.0
    for _ in range(10):
        q = _random_q(rb, slots, rng)
        mj = twin.tool_positions(q[None])[0]
        np_fk = tool_positions(geom, x, q)[0]
        worst = max(worst, float(np.abs(mj - np_fk).max()))
    assert worst <= 1e-9


@pytest.mark.parametrize("model", ["ur5", "irb120"])
def test_identification_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(1)
    geom = ArmGeometry.mounted(load_robot(model), (0.1, 0.2, 0.0), (0, 0, 30))
    q = _random_q(geom.robot, 6, rng)
    x = rng.normal(0, 1e-3, 39)
    J = identification_jacobian(geom, x, q)[0]
    h = 1e-7
    for k in range(39):
        e = np.zeros(39)
        e[k] = h
        fd = (tool_positions(geom, x + e, q)[0] - tool_positions(geom, x - e, q)[0]) / (2 * h)
        np.testing.assert_allclose(J[..., k], fd, atol=1e-7, err_msg=f"parameter {k}")


def test_hand_worked_ur5_zero_pose():
    """At q = 0 the UR5 flange sits at x = a2 + a3, y = -(d4 + d6), z = d1 - d5."""
    rb = load_robot("ur5")
    geom = ArmGeometry.mounted(rb)
    geom_no_tool = ArmGeometry(
        rb.__class__(**{**rb.__dict__, "tool_point": np.zeros(3)}),
        geom.base_position,
        geom.base_rotation,
    )
    p = tool_positions(geom_no_tool, np.zeros(39), np.zeros((1, 6)))[0, 0]
    np.testing.assert_allclose(p, [-0.81725, -0.19145, -0.005491], atol=1e-9)
