"""Forward kinematics and the identification Jacobian of a whole cell in one set of numpy calls.

`kinematics.chain` works on one arm type at a time; a cell step needs FK for every arm (each
with its own robot type and base pose). Stacking the nominal DH tables on a leading arm axis
makes the cost of a step independent of the arm count up to memory bandwidth, which is what
lets the env and the FCL world scale to 64 arms. Same equations as kinematics.chain, checked
against it to 1e-12 m in tests/cells/test_calibration_cell_kinematics.py.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u x v on the last axis (np.cross is several times slower on small arrays)."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], -1)


def rpy_matrices(r: np.ndarray) -> np.ndarray:
    """Rz(rz) Ry(ry) Rx(rx) for r (..., 3) = (rx, ry, rz): (..., 3, 3)."""
    c, s = np.cos(r), np.sin(r)
    cx, cy, cz = c[..., 0], c[..., 1], c[..., 2]
    sx, sy, sz = s[..., 0], s[..., 1], s[..., 2]
    out = np.empty((*r.shape[:-1], 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 0, 2] = (
        cz * cy,
        cz * sy * sx - sz * cx,
        cz * sy * cx + sz * sx,
    )
    out[..., 1, 0], out[..., 1, 1], out[..., 1, 2] = (
        sz * cy,
        sz * sy * sx + cz * cx,
        sz * sy * cx - cz * sx,
    )
    out[..., 2, 0], out[..., 2, 1], out[..., 2, 2] = -sy, cy * sx, cy * cx
    return out


@dataclass
class StackFrames:
    """Frames of every arm and pose: origins (A, N, 7, 3), rotations (A, N, 7, 3, 3),
    mid_x (A, N, 6, 3) (x axis after Rz(theta), before Rx(alpha)), point (A, N, 3)."""

    origins: np.ndarray
    rotations: np.ndarray
    mid_x: np.ndarray
    point: np.ndarray


class ArmStack:
    """Nominal DH tables of A mounted arms, stacked: a, d, alpha, offset, sign (A, 6)."""

    def __init__(self, arms: Sequence[ArmGeometry]) -> None:
        self.arms = list(arms)
        st = lambda f: np.stack([f(g) for g in self.arms])  # noqa: E731
        self.a = st(lambda g: g.robot.a)
        self.d = st(lambda g: g.robot.d)
        self.alpha = st(lambda g: g.robot.alpha)
        self.offset = st(lambda g: g.robot.offset)
        self.sign = st(lambda g: g.robot.sign)
        self.tool = st(lambda g: g.robot.tool_point)
        self.base_position = st(lambda g: g.base_position)
        self.base_rotation = st(lambda g: g.base_rotation)
        self._coef: tuple[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    def _local_coefficients(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint step j as a cos/sin(theta) blend of 4x4 transforms: T_j = C ct + S st + K.

        Columns of Rz(theta) Rx(alpha) Ry(beta) and the translation (a ct, a st, d) are
        linear in (cos theta, sin theta) with coefficients set by alpha, beta, a, d, so the
        per-pose work is three array operations. Arrays are (A, 6, 4, 4); the last parameter
        vector's are kept (the FCL world always asks for the nominal one).
        """
        key = x.tobytes()
        if self._coef is not None and self._coef[0] == key:
            return self._coef[1]
        A = x.shape[0]
        xj = x[:, :30].reshape(A, N_JOINTS, 5)
        d = self.d + xj[:, :, 1]
        a = self.a + xj[:, :, 2]
        alpha = self.alpha + xj[:, :, 3]
        ca, sa = np.cos(alpha), np.sin(alpha)
        cb, sb = np.cos(xj[:, :, 4]), np.sin(xj[:, :, 4])
        C = np.zeros((A, N_JOINTS, 4, 4))
        S = np.zeros((A, N_JOINTS, 4, 4))
        K = np.zeros((A, N_JOINTS, 4, 4))
        # new_x = cb col_x - sb col_z; col_x = (ct, st, 0); col_z = (st sa, -ct sa, ca)
        C[..., 0, 0], S[..., 0, 0] = cb, -sb * sa
        C[..., 1, 0], S[..., 1, 0] = sb * sa, cb
        K[..., 2, 0] = -sb * ca
        # col_y = (-st ca, ct ca, sa)
        S[..., 0, 1], C[..., 1, 1], K[..., 2, 1] = -ca, ca, sa
        # new_z = sb col_x + cb col_z
        C[..., 0, 2], S[..., 0, 2] = sb, cb * sa
        C[..., 1, 2], S[..., 1, 2] = -cb * sa, sb
        K[..., 2, 2] = cb * ca
        # t = (a ct, a st, d), homogeneous row (0, 0, 0, 1)
        C[..., 0, 3], S[..., 1, 3], K[..., 2, 3] = a, a, d
        K[..., 3, 3] = 1.0
        self._coef = (key, (C[:, None], S[:, None], K[:, None]))
        return self._coef[1]

    def frames(self, x: np.ndarray, q: np.ndarray) -> StackFrames:
        """All frames for parameters x (A, 39) and joints q (A, N, 6)."""
        A, N = q.shape[:2]
        theta = self.sign[:, None] * q + self.offset[:, None] + x[:, None, 0:30:5]
        ct, st = np.cos(theta), np.sin(theta)
        C, S, K = self._local_coefficients(x)
        local = ct[..., None, None] * C + st[..., None, None] * S + K  # (A, N, 6, 4, 4)
        T = np.empty((A, N, N_JOINTS + 1, 4, 4))
        base = np.zeros((A, 4, 4))
        base[:, :3, :3] = rpy_matrices(x[:, 33:36]) @ self.base_rotation
        base[:, :3, 3] = self.base_position + x[:, 30:33]
        base[:, 3, 3] = 1.0
        T[:, :, 0] = base[:, None]
        for j in range(N_JOINTS):
            T[:, :, j + 1] = T[:, :, j] @ local[:, :, j]
        origins, rotations = T[..., :3, 3], T[..., :3, :3]
        # x axis after Rz(theta_j) = R_{j-1} (ct, st, 0).
        R_prev = rotations[:, :, :N_JOINTS]
        mid_x = R_prev[..., 0] * ct[..., None] + R_prev[..., 1] * st[..., None]
        tool = np.ones((A, 1, 4, 1))
        tool[:, 0, :3, 0] = self.tool + x[:, 36:39]
        point = (T[:, :, N_JOINTS] @ tool)[..., :3, 0]
        return StackFrames(origins, rotations, mid_x, point)

    def points(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tool points (A, N, 3)."""
        return self.frames(x, q).point

    def jacobian(
        self, x: np.ndarray, q: np.ndarray, skip: int = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Identification Jacobian (A, N - skip, 3, 39) of poses q[:, skip:] and the tool
        points (A, N, 3) of all of q: the first `skip` poses only need FK (validation poses
        evaluated in the same pass)."""
        c = self.frames(x, q)
        A = q.shape[0]
        N = q.shape[1] - skip
        p = c.point[:, skip:]
        org, rot = c.origins[:, skip:], c.rotations[:, skip:]
        z_prev = rot[:, :, :N_JOINTS, :, 2]  # (A, N, 6, 3)
        y_j = rot[:, :, 1:, :, 1]
        mid_x = c.mid_x[:, skip:]
        to_p_prev = p[:, :, None] - org[:, :, :N_JOINTS]
        to_p = p[:, :, None] - org[:, :, 1:]
        J = np.empty((A, N, 3, N_PARAMS))
        # dtheta: z_{j-1} x (p - o_{j-1}); dalpha: x_mid x (p - o_j); dbeta: y_j x (p - o_j),
        # in one cross product over a stacked axis.
        crosses = _cross(np.stack([z_prev, mid_x, y_j], 2), np.stack([to_p_prev, to_p, to_p], 2))
        J[..., 0:30:5] = crosses[:, :, 0].swapaxes(-1, -2)
        J[..., 1:30:5] = z_prev.swapaxes(-1, -2)
        J[..., 2:30:5] = mid_x.swapaxes(-1, -2)
        J[..., 3:30:5] = crosses[:, :, 1].swapaxes(-1, -2)
        J[..., 4:30:5] = crosses[:, :, 2].swapaxes(-1, -2)
        J[..., 30:33] = np.eye(3)
        ry, rz = x[:, 34], x[:, 35]
        cz, sz, cy, sy = np.cos(rz), np.sin(rz), np.cos(ry), np.sin(ry)
        # R = Rz Ry Rx: rz turns about world z, ry about Rz e_y, rx about Rz Ry e_x.
        ax = np.zeros((A, 3, 3))
        ax[:, 0] = np.stack([cz * cy, sz * cy, -sy], -1)
        ax[:, 1, 0], ax[:, 1, 1] = -sz, cz
        ax[:, 2, 2] = 1.0
        arm = (p - org[:, :, 0])[:, :, None, :]  # (A, N, 1, 3)
        J[..., 33:36] = _cross(ax[:, None], arm).swapaxes(-1, -2)
        J[..., 36:39] = rot[:, :, N_JOINTS]
        return J, c.point
