"""The cell's stacked kinematics (arm_stack) is kinematics.chain for every arm at once, and
agrees with the MuJoCo twin like the one-arm kernel does."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.kinematics import ArmGeometry, chain, identification_jacobian
from fleetcal.cells.robot import load_robot
from fleetcal.cells.twin_model import TwinModel

ARMS = [
    ArmGeometry.mounted(load_robot(m), (0.7 * i, -0.3 * i, 0.05 * i), (2.0 * i, -3.0, 25.0 * i))
    for i, m in enumerate(["ur5", "irb120", "ur5"])
]


def _inputs(n: int = 7, scale: float = 3e-3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(4)
    return rng.normal(0.0, scale, (len(ARMS), 39)), rng.uniform(-3.0, 3.0, (len(ARMS), n, 6))


def test_frames_and_jacobian_equal_the_one_arm_kernel() -> None:
    x, q = _inputs()
    stack = ArmStack(ARMS)
    f = stack.frames(x, q)
    J, points = stack.jacobian(x, q, skip=2)
    for a, geom in enumerate(ARMS):
        ref = chain(geom, x[a], q[a])
        np.testing.assert_allclose(f.origins[a], ref.origins[0], atol=1e-12)
        np.testing.assert_allclose(f.rotations[a], ref.rotations[0], atol=1e-12)
        np.testing.assert_allclose(f.mid_x[a], ref.mid_x[0], atol=1e-12)
        np.testing.assert_allclose(points[a], ref.point[0], atol=1e-12)
        J_ref = identification_jacobian(geom, x[a], q[a, 2:])[0]
        np.testing.assert_allclose(J[a], J_ref, atol=1e-12)


def test_points_agree_with_the_mujoco_twin() -> None:
    x, q = _inputs(n=5)
    twin = TwinModel(ARMS, 5)
    twin.set_geometry_all(x, np.ones(len(ARMS)))
    np.testing.assert_allclose(ArmStack(ARMS).points(x, q), twin.tool_positions(q), atol=1e-9)
