"""The identification Jacobian's joint columns come from a compiled loop, and the least-squares
calibrators walk the chain once per evaluation: both give the bits of the numpy code they
replace (the classic calibrators' recorded traces stay reproducible)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.kinematics import (
    ArmGeometry,
    chain,
    chain_jacobian,
    identification_jacobian,
    rot_y,
    rot_z,
    tool_positions,
)
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS, load_robot
from fleetcal.policies.base import CalibrationProblem

ARMS = [
    ArmGeometry.mounted(load_robot("ur5"), (0.4, -0.2, 0.1), (1.0, -2.0, 30.0)),
    ArmGeometry.mounted(load_robot("irb120"), (0.0, 0.0, 0.0)),
]


def _numpy_jacobian(geom: ArmGeometry, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The Jacobian as numpy computed it before the compiled columns (the reference)."""
    c = chain(geom, x, q)
    R, N = c.point.shape[:2]
    J = np.zeros((R, N, 3, N_PARAMS))
    p = c.point
    for j in range(N_JOINTS):
        o_prev, z_prev = c.origins[:, :, j], c.rotations[:, :, j, :, 2]
        o_j, y_j = c.origins[:, :, j + 1], c.rotations[:, :, j + 1, :, 1]
        xm = c.mid_x[:, :, j]
        k = 5 * j
        J[..., k] = np.cross(z_prev, p - o_prev)
        J[..., k + 1] = z_prev
        J[..., k + 2] = xm
        J[..., k + 3] = np.cross(xm, p - o_j)
        J[..., k + 4] = np.cross(y_j, p - o_j)
    ob = c.origins[:, :, 0]
    J[..., 30:33] = np.eye(3)
    dr = np.broadcast_to(np.asarray(x, float), (R, N_PARAMS))[:, 33:36]
    for r in range(R):
        ry, rz = dr[r, 1], dr[r, 2]
        ax_y = rot_z(rz) @ np.array([0.0, 1.0, 0.0])
        ax_x = rot_z(rz) @ rot_y(ry) @ np.array([1.0, 0.0, 0.0])
        arm = p[r] - ob[r]
        J[r, :, :, 33] = np.cross(ax_x, arm)
        J[r, :, :, 34] = np.cross(ax_y, arm)
        J[r, :, :, 35] = np.cross(np.array([0.0, 0.0, 1.0]), arm)
    J[..., 36:39] = c.rotations[:, :, N_JOINTS]
    return J


@pytest.mark.parametrize("arm", range(len(ARMS)))
def test_compiled_joint_columns_give_numpys_bits(arm: int) -> None:
    geom, rng = ARMS[arm], np.random.default_rng(arm)
    for _ in range(20):
        R, N = int(rng.integers(1, 4)), int(rng.integers(1, 40))
        x = rng.normal(0, 3e-3, (R, N_PARAMS))
        q = rng.uniform(-np.pi, np.pi, (R, N, N_JOINTS))
        assert np.array_equal(identification_jacobian(geom, x, q), _numpy_jacobian(geom, x, q))
    x1, q1 = rng.normal(0, 3e-3, N_PARAMS), rng.uniform(-3, 3, (17, N_JOINTS))  # unbatched
    assert np.array_equal(identification_jacobian(geom, x1, q1), _numpy_jacobian(geom, x1, q1))


def test_one_chain_gives_the_residual_and_jacobian_of_two() -> None:
    rng = np.random.default_rng(7)
    geom = ARMS[0]
    problem = CalibrationProblem(
        geom,
        np.arange(N_PARAMS),
        CalibrationProblem.default_trust(),
        CalibrationProblem.default_prior(),
        1e-5,
    )
    x = rng.normal(0, 2e-3, N_PARAMS)
    q = rng.uniform(-3, 3, (25, N_JOINTS))
    points = tool_positions(geom, np.zeros(N_PARAMS), q)[0] + rng.normal(0, 1e-4, (25, 3))
    r, J = problem.residual_and_jacobian(x, q, points)
    r_two = (points - tool_positions(geom, x, q)[0]).reshape(-1)
    J_two = _numpy_jacobian(geom, x, q)[0].reshape(-1, N_PARAMS)
    assert np.array_equal(r, r_two) and np.array_equal(J, J_two)
    assert np.array_equal(problem.residual(x, q, points), r_two)
    c = chain(geom, x, q)
    assert np.array_equal(chain_jacobian(geom, x, q, c), identification_jacobian(geom, x, q))
