"""Relative body transforms of the twin's kinematic tree for a given (true) parameter vector.

MuJoCo body k's pose relative to its parent, chosen so that the hinge of link j is the local z
axis and the whole chain equals the DH model of kinematics.py (with Hayati beta). This builds
the MJCF; every later update of the true geometry goes through twin_kernels.write_bodies.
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
