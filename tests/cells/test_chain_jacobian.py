"""The chain builds its frames without np.stack and broadcast_to, the identification Jacobian's
joint columns come from a compiled loop, and the least-squares calibrators walk the chain once
per evaluation: each gives the bits of the numpy code it replaces (the classic calibrators'
recorded traces stay reproducible)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.kinematics import (
    ArmGeometry,
    ChainState,
    chain,
    chain_jacobian,
    cross3,
    identification_jacobian,
    rot_y,
    rot_z,
    rpy_matrix,
    tool_positions,
)
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS, load_robot
from fleetcal.policies.base import CalibrationProblem


def _assert_same_bits(a: np.ndarray, b: np.ndarray) -> None:
    """Equal values and equal signs of zero (np.array_equal alone takes -0.0 for 0.0)."""
    assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


ARMS = [
    ArmGeometry.mounted(load_robot("ur5"), (0.4, -0.2, 0.1), (1.0, -2.0, 30.0)),
    ArmGeometry.mounted(load_robot("irb120"), (0.0, 0.0, 0.0)),
]


def _numpy_chain(geom: ArmGeometry, x: np.ndarray, q: np.ndarray, length_scale=1.0) -> ChainState:
    """The chain as it was built with np.stack and broadcast_to (the reference)."""
    x, q = np.asarray(x, float), np.asarray(q, float)
    q = q[None] if q.ndim == 2 else q
    x = np.broadcast_to(x, (q.shape[0], N_PARAMS)) if x.ndim == 1 else x
    R, N = q.shape[:2]
    rb = geom.robot
    scale = np.broadcast_to(np.asarray(length_scale, float), (R,))[:, None]
    xj = x[:, :30].reshape(R, N_JOINTS, 5)
    theta = rb.sign * q + rb.offset + xj[:, None, :, 0]
    d = (rb.d * scale + xj[:, :, 1])[:, None, :]
    a = (rb.a * scale + xj[:, :, 2])[:, None, :]
    alpha = (rb.alpha + xj[:, :, 3])[:, None, :]
    beta = xj[:, :, 4][:, None, :]
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    col_x = np.stack([ct, st, np.zeros_like(ct)], -1)
    col_y = np.stack([-st * ca, ct * ca, np.broadcast_to(sa, ct.shape)], -1)
    col_z = np.stack([st * sa, -ct * sa, np.broadcast_to(ca, ct.shape)], -1)
    cbe, sbe = cb[..., None], sb[..., None]
    new_x = cbe * col_x - sbe * col_z
    new_z = sbe * col_x + cbe * col_z
    local_R = np.stack([new_x, col_y, new_z], -1)
    local_t = np.stack([a * ct, a * st, np.broadcast_to(d, ct.shape)], -1)
    Rb = np.stack([rpy_matrix(*r) for r in x[:, 33:36]]) @ geom.base_rotation
    ob = geom.base_position + x[:, 30:33]
    origins = np.empty((R, N, N_JOINTS + 1, 3))
    rotations = np.empty((R, N, N_JOINTS + 1, 3, 3))
    mid_x = np.empty((R, N, N_JOINTS, 3))
    Rc = np.broadcast_to(Rb[:, None], (R, N, 3, 3))
    oc = np.broadcast_to(ob[:, None], (R, N, 3))
    origins[:, :, 0] = oc
    rotations[:, :, 0] = Rc
    for j in range(N_JOINTS):
        mid_x[:, :, j] = np.einsum("rnij,rnj->rni", Rc, col_x[:, :, j])
        oc = oc + np.einsum("rnij,rnj->rni", Rc, local_t[:, :, j])
        Rc = Rc @ local_R[:, :, j]
        origins[:, :, j + 1] = oc
        rotations[:, :, j + 1] = Rc
    tool = rb.tool_point * scale + x[:, 36:39]
    point = oc + np.einsum("rnij,rj->rni", Rc, tool)
    return ChainState(origins, rotations, mid_x, point)


@pytest.mark.parametrize("arm", range(len(ARMS)))
def test_the_chain_gives_the_bits_of_the_stacked_one(arm: int) -> None:
    geom, rng = ARMS[arm], np.random.default_rng(10 + arm)
    cases = []
    for _ in range(20):
        R, N = int(rng.integers(1, 4)), int(rng.integers(0, 40))
        scale = rng.choice([1.0, 1.0002, None])
        ls = rng.uniform(0.999, 1.001, R) if scale is None else float(scale)
        cases.append((rng.normal(0, 3e-3, (R, N_PARAMS)), rng.uniform(-4, 4, (R, N, 6)), ls))
    cases.append((rng.normal(0, 3e-3, N_PARAMS), rng.uniform(-4, 4, (9, 6)), 1.0))  # unbatched
    cases.append((rng.normal(0, 3e-3, N_PARAMS), rng.uniform(-4, 4, (3, 5, 6)), 1.0))
    cases.append((rng.normal(0, 3e-3, (2, N_PARAMS)), np.zeros((2, 0, 6)), 1.0))  # no poses
    for x, q, ls in cases:
        new, old = chain(geom, x, q, ls), _numpy_chain(geom, x, q, ls)
        for field in ("origins", "rotations", "mid_x", "point"):
            _assert_same_bits(getattr(new, field), getattr(old, field))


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
        _assert_same_bits(identification_jacobian(geom, x, q), _numpy_jacobian(geom, x, q))
    x1, q1 = rng.normal(0, 3e-3, N_PARAMS), rng.uniform(-3, 3, (17, N_JOINTS))  # unbatched
    _assert_same_bits(identification_jacobian(geom, x1, q1), _numpy_jacobian(geom, x1, q1))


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


def test_cross3_gives_numpys_cross_bits_broadcast() -> None:
    rng = np.random.default_rng(5)
    for sa, sb in [((3,), (40, 3)), ((7, 6, 3), (7, 6, 3)), ((7, 1, 3), (1, 6, 3)), ((3,), (3,))]:
        a, b = rng.normal(size=sa), rng.normal(size=sb)
        a.flat[::5] = 0.0  # exact zeros keep their signs as np.cross gives them
        _assert_same_bits(cross3(a, b), np.cross(a, b))
