"""Forward kinematics and the identification Jacobian of a whole cell in one set of numpy calls.

`kinematics.chain` works on one arm type at a time; a cell step needs FK for every arm (each
with its own robot type and base pose). Stacking the nominal DH tables on a leading arm axis
makes the cost of a step independent of the arm count up to memory bandwidth, which is what
lets the env and the FCL world scale to 64 arms. Same equations as kinematics.chain, checked
against it to 1e-12 m in tests/cells/test_arm_stack.py.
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

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    def _local_coefficients(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint step j as cos/sin(theta) blends: [R | t] = C cos(theta) + S sin(theta) + K.

        Columns of Rz(theta) Rx(alpha) Ry(beta) and the translation (a ct, a st, d) are
        linear in (cos theta, sin theta) with coefficients set by alpha, beta, a, d, so the
        per-pose work is three array operations. Arrays are (A, 6, 3, 4): R columns, then t.
        """
        A = x.shape[0]
        xj = x[:, :30].reshape(A, N_JOINTS, 5)
        d = self.d + xj[:, :, 1]
        a = self.a + xj[:, :, 2]
        alpha = self.alpha + xj[:, :, 3]
        ca, sa = np.cos(alpha), np.sin(alpha)
        cb, sb = np.cos(xj[:, :, 4]), np.sin(xj[:, :, 4])
        C = np.zeros((A, N_JOINTS, 3, 4))
        S = np.zeros((A, N_JOINTS, 3, 4))
        K = np.zeros((A, N_JOINTS, 3, 4))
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
        # t = (a ct, a st, d)
        C[..., 0, 3], S[..., 1, 3], K[..., 2, 3] = a, a, d
        return C, S, K

    def frames(self, x: np.ndarray, q: np.ndarray) -> StackFrames:
        """All frames for parameters x (A, 39) and joints q (A, N, 6)."""
        A, N = q.shape[:2]
        theta = self.sign[:, None] * q + self.offset[:, None] + x[:, None, 0:30:5]
        ct, st = np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]
        C, S, K = self._local_coefficients(x)
        local = ct * C[:, None] + st * S[:, None] + K[:, None]  # (A, N, 6, 3, 4)
        Rb = rpy_matrices(x[:, 33:36]) @ self.base_rotation  # (A, 3, 3)
        ob = self.base_position + x[:, 30:33]
        origins = np.empty((A, N, N_JOINTS + 1, 3))
        rotations = np.empty((A, N, N_JOINTS + 1, 3, 3))
        origins[:, :, 0] = ob[:, None]
        rotations[:, :, 0] = Rb[:, None]
        Rc = rotations[:, :, 0]
        for j in range(N_JOINTS):
            step = Rc @ local[:, :, j]  # (A, N, 3, 4): new rotation | rotated translation
            origins[:, :, j + 1] = origins[:, :, j] + step[..., 3]
            rotations[:, :, j + 1] = Rc = step[..., :3]
        # x axis after Rz(theta_j) = R_{j-1} (ct, st, 0).
        mid_x = (
            rotations[:, :, :N_JOINTS, :, 0] * ct[..., 0]
            + rotations[:, :, :N_JOINTS, :, 1] * st[..., 0]
        )
        tool = self.tool + x[:, 36:39]
        point = origins[:, :, N_JOINTS] + (Rc @ tool[:, None, :, None])[..., 0]
        return StackFrames(origins, rotations, mid_x, point)

    def points(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tool points (A, N, 3)."""
        return self.frames(x, q).point

    def jacobian(self, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Identification Jacobian (A, N, 3, 39) and tool points (A, N, 3)."""
        c = self.frames(x, q)
        A, N = q.shape[:2]
        p = c.point[:, :, None, :]  # (A, N, 1, 3)
        z_prev = c.rotations[:, :, :N_JOINTS, :, 2]  # (A, N, 6, 3)
        y_j = c.rotations[:, :, 1:, :, 1]
        to_p_prev = p - c.origins[:, :, :N_JOINTS]
        to_p = p - c.origins[:, :, 1:]
        cols = np.stack(
            [
                _cross(z_prev, to_p_prev),
                z_prev,
                c.mid_x,
                _cross(c.mid_x, to_p),
                _cross(y_j, to_p),
            ],
            -1,
        )  # (A, N, 6, 3, 5)
        J = np.empty((A, N, 3, N_PARAMS))
        J[..., :30] = cols.transpose(0, 1, 3, 2, 4).reshape(A, N, 3, 30)
        J[..., 30:33] = np.eye(3)
        rx, ry, rz = x[:, 33], x[:, 34], x[:, 35]
        del rx
        cz, sz, cy, sy = np.cos(rz), np.sin(rz), np.cos(ry), np.sin(ry)
        zeros = np.zeros(A)
        ax_z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (A, 3))
        ax_y = np.stack([-sz, cz, zeros], -1)
        ax_x = np.stack([cz * cy, sz * cy, -sy], -1)
        arm = c.point - c.origins[:, :, 0]
        J[..., 33] = _cross(ax_x[:, None], arm)
        J[..., 34] = _cross(ax_y[:, None], arm)
        J[..., 35] = _cross(ax_z[:, None], arm)
        J[..., 36:39] = c.rotations[:, :, N_JOINTS]
        return J, c.point
