"""The compiled pose kernels give the numpy definitions' answers."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import pose_kernels
from fleetcal.cells.inverse_kinematics import joint_jacobian, solve_positions
from fleetcal.cells.kinematics import ArmGeometry, chain
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.pose_library import FLOOR_MARGIN_M
from fleetcal.cells.poses import default_region, sample_in_region
from fleetcal.cells.robot import load_robot


def _geom(model: str) -> ArmGeometry:
    return ArmGeometry.mounted(load_robot(model), (0.4, -0.2, 0.1), (0.0, 0.0, 70.0))


def _numpy_accept(geom: ArmGeometry, q: np.ndarray, center, size) -> np.ndarray:
    """The region test on kinematics.chain (the definition)."""
    c = chain(geom, np.zeros(N_PARAMS), q)
    local = (c.point[0] - center) @ geom.base_rotation
    inside = np.all(np.abs(local) <= size / 2, axis=1)
    heights = (c.origins[0] - geom.base_position) @ geom.base_rotation[:, 2]
    return inside & np.all(heights[:, 2:] > -FLOOR_MARGIN_M, axis=1)


@pytest.mark.parametrize("model", ["ur5", "irb120"])
def test_region_mask_makes_the_numpy_decisions(model: str) -> None:
    geom = _geom(model)
    region = default_region(geom.robot)
    center = geom.base_position + geom.base_rotation @ np.asarray(region.center_m)
    size = np.asarray(region.size_m) * 1.2
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (40000, 6))
    want = _numpy_accept(geom, q, center, size)
    keep, hits = pose_kernels.region_mask(
        *pose_kernels.arm_table(geom), q, center, size / 2, FLOOR_MARGIN_M, 10**9
    )
    assert 50 < want.sum() < len(q)  # the test sees both answers
    np.testing.assert_array_equal(keep, want)
    assert hits == want.sum()


def _numpy_ik(geom, targets, q0, iterations=60, damping=1e-3, tol_m=1e-7):
    """Damped least squares on joint_jacobian (numpy), the definition of the kernel."""
    rb = geom.robot
    q = np.clip(np.array(q0, float), rb.lower, rb.upper)
    for _ in range(iterations):
        p, J = joint_jacobian(geom, q)
        err = targets - p
        if np.all(np.linalg.norm(err, axis=1) < tol_m):
            break
        JJt = J @ np.swapaxes(J, 1, 2) + damping**2 * np.eye(3)
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, err[..., None])[..., 0])
        step = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, 0.5 / np.maximum(step, 1e-12))
        q = np.clip(q + dq, rb.lower, rb.upper)
    p, _ = joint_jacobian(geom, q)
    return q, np.linalg.norm(targets - p, axis=1) < 1e-5


@pytest.mark.parametrize("model", ["ur5", "irb120"])
def test_ik_kernel_follows_the_numpy_iteration(model: str) -> None:
    geom = _geom(model)
    rng = np.random.default_rng(4)
    region = default_region(geom.robot)
    goal = sample_in_region(geom, region, 30, rng)
    targets = chain(geom, np.zeros(N_PARAMS), goal).point[0]
    targets[-3:] += 5.0  # out of reach: must come back unconverged
    q0 = np.clip(goal + rng.normal(0, 0.3, goal.shape), geom.robot.lower, geom.robot.upper)
    q, ok = solve_positions(geom, targets, q0)
    q_ref, ok_ref = _numpy_ik(geom, targets, q0)
    np.testing.assert_array_equal(ok, ok_ref)
    assert ok[:-3].all() and not ok[-3:].any()
    np.testing.assert_allclose(q[ok], q_ref[ok], atol=1e-12, rtol=0)
    reached = chain(geom, np.zeros(N_PARAMS), q[ok]).point[0]
    np.testing.assert_allclose(reached, targets[ok], atol=1e-6)
    p_kernel = pose_kernels.tool_points(*pose_kernels.arm_table(geom), goal)
    np.testing.assert_allclose(p_kernel, chain(geom, np.zeros(N_PARAMS), goal).point[0], atol=1e-12)
