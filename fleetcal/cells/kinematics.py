"""Batched forward kinematics and the identification Jacobian over (robots x poses).

Numpy, no I/O: this is what every estimator believes about its arm. The same chain with
the true parameters is what the MuJoCo twin compiles, and the two agree to 1e-9 m. The
Jacobian's joint columns come from a compiled loop (kin_kernels), loaded on first use so
that importing this module does not load numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS, Robot


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rpy_matrix(rx: float, ry: float, rz: float) -> np.ndarray:
    """R = Rz(rz) Ry(ry) Rx(rx), the fixed-axis roll-pitch-yaw convention."""
    return rot_z(rz) @ rot_y(ry) @ rot_x(rx)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of 3-vectors a, b (..., 3), broadcast: the same products and differences, so
    the same bits, without np.cross's axis handling (which cost more than its arithmetic on
    the few poses of a calibrator's batch)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


@dataclass(frozen=True)
class ArmGeometry:
    """Nominal kinematics of one mounted arm: the robot type plus its base pose in the cell."""

    robot: Robot
    base_position: np.ndarray  # (3,) world
    base_rotation: np.ndarray  # (3, 3) world-from-base

    @staticmethod
    def mounted(robot: Robot, position=(0.0, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0)) -> ArmGeometry:
        rx, ry, rz = np.deg2rad(rpy_deg)
        return ArmGeometry(robot, np.asarray(position, float), rpy_matrix(rx, ry, rz))


@dataclass
class ChainState:
    """Frames of a batch of chains: origins (..., 7, 3) and rotations (..., 7, 3, 3).

    Index 0 is the base frame, index j the frame after joint j; `point` is the tool point.
    """

    origins: np.ndarray
    rotations: np.ndarray
    mid_x: np.ndarray  # (..., 6, 3) x-axis of frame j before Rx(alpha), i.e. after Rz(theta)
    point: np.ndarray  # (..., 3)


def _as_batch(x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, float)
    q = np.asarray(q, float)
    if q.ndim == 2:
        q = q[None]
    if x.shape == (N_PARAMS,) and q.shape[0] == 1:  # a view: cheaper than broadcast_to
        x = x[None]
    elif x.ndim == 1:
        x = np.broadcast_to(x, (q.shape[0], N_PARAMS))
    return x, q


def chain(geom: ArmGeometry, x: np.ndarray, q: np.ndarray, length_scale=1.0) -> ChainState:
    """All frames for parameters x (R, 39) or (39,) and joints q (R, N, 6) or (N, 6).

    length_scale (scalar or (R,)) multiplies every nominal length: thermal expansion in the twin.
    """
    x, q = _as_batch(x, q)
    R, N = q.shape[:2]
    rb = geom.robot
    if isinstance(length_scale, float | int):
        scale = np.full((R, 1), float(length_scale))
    else:
        scale = np.broadcast_to(np.asarray(length_scale, float), (R,))[:, None]
    xj = x[:, :30].reshape(R, N_JOINTS, 5)
    theta = rb.sign * q + rb.offset + xj[:, None, :, 0]  # (R, N, 6)
    d = (rb.d * scale + xj[:, :, 1])[:, None, :]
    a = (rb.a * scale + xj[:, :, 2])[:, None, :]
    alpha = (rb.alpha + xj[:, :, 3])[:, None, :]
    beta = xj[:, :, 4][:, None, :]
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    # Columns of Rz(theta) Rx(alpha) Ry(beta); the translation of the DH step is (a ct, a st, d).
    # Written into preallocated arrays (a chain is called thousands of times per episode with
    # a few poses, where np.stack's and broadcast_to's overhead was most of its cost).
    cols = (*ct.shape, 3)
    col_x = np.zeros(cols)
    col_x[..., 0], col_x[..., 1] = ct, st
    col_y = np.empty(cols)
    col_y[..., 0], col_y[..., 1], col_y[..., 2] = -st * ca, ct * ca, sa
    col_z = np.empty(cols)
    col_z[..., 0], col_z[..., 1], col_z[..., 2] = st * sa, -ct * sa, ca
    cbe, sbe = cb[..., None], sb[..., None]
    local_R = np.empty((*ct.shape, 3, 3))  # (R, N, 6, 3, 3), columns new_x, col_y, new_z
    local_R[..., 0] = cbe * col_x - sbe * col_z
    local_R[..., 1] = col_y
    local_R[..., 2] = sbe * col_x + cbe * col_z
    local_t = np.empty(cols)  # (R, N, 6, 3)
    local_t[..., 0], local_t[..., 1], local_t[..., 2] = a * ct, a * st, d

    base_rot = geom.base_rotation
    dr = x[:, 33:36]
    if R == 1:
        Rb = (rpy_matrix(*dr[0]) @ base_rot)[None]  # (1, 3, 3)
    else:
        Rb = np.stack([rpy_matrix(*r) for r in dr]) @ base_rot  # (R, 3, 3)
    ob = geom.base_position + x[:, 30:33]  # (R, 3)
    origins = np.empty((R, N, N_JOINTS + 1, 3))
    rotations = np.empty((R, N, N_JOINTS + 1, 3, 3))
    mid_x = np.empty((R, N, N_JOINTS, 3))
    Rc, oc = Rb[:, None], ob[:, None]  # (R, 1, 3, 3), (R, 1, 3): broadcast along the poses
    origins[:, :, 0] = oc
    rotations[:, :, 0] = Rc
    for j in range(N_JOINTS):
        mid_x[:, :, j] = np.einsum("rnij,rnj->rni", Rc, col_x[:, :, j])
        oc = oc + np.einsum("rnij,rnj->rni", Rc, local_t[:, :, j])
        Rc = Rc @ local_R[:, :, j]
        origins[:, :, j + 1] = oc
        rotations[:, :, j + 1] = Rc
    tool = rb.tool_point * scale + x[:, 36:39]  # (R, 3)
    point = oc + np.einsum("rnij,rj->rni", Rc, tool)
    return ChainState(origins, rotations, mid_x, point)


def tool_positions(geom: ArmGeometry, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Tool-point positions (R, N, 3) in the world frame."""
    return chain(geom, x, q).point


def identification_jacobian(geom: ArmGeometry, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """d(tool point)/dx, shape (R, N, 3, 39), analytic (screw axes of each elementary motion)."""
    return chain_jacobian(geom, x, q, chain(geom, x, q))


def chain_jacobian(geom: ArmGeometry, x: np.ndarray, q: np.ndarray, c: ChainState) -> np.ndarray:
    """identification_jacobian from c, the chain already computed at (x, q): a solver that
    needs the residual and the Jacobian at one point walks the chain once."""
    from fleetcal.cells import kin_kernels  # numba: loaded by the first Jacobian

    R, N = c.point.shape[:2]
    J = np.zeros((R, N, 3, N_PARAMS))
    p = c.point
    kin_kernels.chain_joint_columns(c.origins, c.rotations, c.mid_x, p, J)
    ob = c.origins[:, :, 0]
    dr = _as_batch(x, q)[0][:, 33:36]
    for r in range(R):
        ry, rz = dr[r, 1], dr[r, 2]
        # R = Rz(rz) Ry(ry) Rx(rx): rz turns about world z, ry about Rz ey, rx about Rz Ry ex.
        ax_z = np.array([0.0, 0.0, 1.0])
        ax_y = rot_z(rz) @ np.array([0.0, 1.0, 0.0])
        ax_x = rot_z(rz) @ rot_y(ry) @ np.array([1.0, 0.0, 0.0])
        arm = p[r] - ob[r]
        J[r, :, :, 33] = cross3(ax_x, arm)
        J[r, :, :, 34] = cross3(ax_y, arm)
        J[r, :, :, 35] = cross3(ax_z, arm)
    return J
