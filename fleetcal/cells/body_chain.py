"""Relative body transforms of the twin's kinematic tree for a given (true) parameter vector.

MuJoCo body k's pose relative to its parent, chosen so that the hinge of link j is the local z
axis and the whole chain equals the DH model of kinematics.py (with Hayati beta).
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry, rot_x, rot_y, rot_z, rpy_matrix
from fleetcal.cells.robot import N_JOINTS


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def body_transforms(
    geom: ArmGeometry, x: np.ndarray, length_scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (8, 3) and quaternions (8, 4) of base, link1..link6, flange; tool site (3,).

    Bodies: base (in world), link1 (in base), link j+1 (in link j), flange (in link6).
    """
    rb = geom.robot
    xj = np.asarray(x[:30]).reshape(N_JOINTS, 5)
    pos = np.zeros((N_JOINTS + 2, 3))
    rots = [np.eye(3)] * (N_JOINTS + 2)
    rots[0] = rpy_matrix(*x[33:36]) @ geom.base_rotation
    pos[0] = geom.base_position + x[30:33]
    rots[1] = rot_z(rb.offset[0] + xj[0, 0])
    for j in range(N_JOINTS):
        d = rb.d[j] * length_scale + xj[j, 1]
        a = rb.a[j] * length_scale + xj[j, 2]
        R = rot_x(rb.alpha[j] + xj[j, 3]) @ rot_y(xj[j, 4])
        pos[j + 2] = [a, 0.0, d]
        if j + 1 < N_JOINTS:
            R = R @ rot_z(rb.offset[j + 1] + xj[j + 1, 0])
        rots[j + 2] = R
    quats = np.stack([mat_to_quat(R) for R in rots])
    tool = rb.tool_point * length_scale + x[36:39]
    return pos, quats, tool


def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternion arrays (..., 4), (w, x, y, z)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        -1,
    )


def _axis_quat(angle: np.ndarray, axis: int) -> np.ndarray:
    out = np.zeros((*np.shape(angle), 4))
    out[..., 0] = np.cos(angle / 2)
    out[..., 1 + axis] = np.sin(angle / 2)
    return out


STATIC_COLUMNS = np.r_[3:30:5, 4:30:5, 33:36]  # dalpha, dbeta, base rotation


def static_quaternions(
    alpha_nom: np.ndarray, base_quat: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The parts of body_transforms_batch that depend only on x[:, STATIC_COLUMNS]: base
    body quaternion (A, 4) and Rx(alpha) Ry(beta) per link (A, 6, 4). Wear and heat never
    change them, so the twin computes them once per truth."""
    A = x.shape[0]
    xj = x[:, :30].reshape(A, N_JOINTS, 5)
    rx, ry, rz = x[:, 33], x[:, 34], x[:, 35]
    q_err = _quat_mul(_quat_mul(_axis_quat(rz, 2), _axis_quat(ry, 1)), _axis_quat(rx, 0))
    q_ab = _quat_mul(_axis_quat(alpha_nom + xj[:, :, 3], 0), _axis_quat(xj[:, :, 4], 1))
    return _quat_mul(q_err, base_quat), q_ab


def body_transforms_batch(
    a_nom: np.ndarray,
    d_nom: np.ndarray,
    alpha_nom: np.ndarray,
    offset_nom: np.ndarray,
    tool_nom: np.ndarray,
    base_pos: np.ndarray,
    base_quat: np.ndarray,
    x: np.ndarray,
    length_scale: np.ndarray,
    static: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """body_transforms for A arms at once: nominal arrays (A, 6), tool (A, 3), base pose
    (A, 3)/(A, 4), x (A, 39), scale (A,). Returns pos (A, 8, 3), quat (A, 8, 4), tool (A, 3).
    static: static_quaternions(alpha_nom, base_quat, x) if already known."""
    A = x.shape[0]
    xj = x[:, :30].reshape(A, N_JOINTS, 5)
    s = np.asarray(length_scale, float)[:, None]
    pos = np.zeros((A, N_JOINTS + 2, 3))
    quat = np.zeros((A, N_JOINTS + 2, 4))
    q_base, q_ab = static if static is not None else static_quaternions(alpha_nom, base_quat, x)
    quat[:, 0] = q_base
    pos[:, 0] = base_pos + x[:, 30:33]
    theta0 = offset_nom + xj[:, :, 0]  # (A, 6)
    quat[:, 1] = _axis_quat(theta0[:, 0], 2)
    pos[:, 2:, 0] = a_nom * s + xj[:, :, 2]
    pos[:, 2:, 2] = d_nom * s + xj[:, :, 1]
    q_next = np.concatenate([_axis_quat(theta0[:, 1:], 2), _axis_quat(np.zeros((A, 1)), 2)], 1)
    quat[:, 2:] = _quat_mul(q_ab, q_next)
    return pos, quat, tool_nom * s + x[:, 36:39]
