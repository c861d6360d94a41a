"""Forward kinematics and the identification Jacobian of a whole cell in one kernel call.

`kinematics.chain` works on one arm type at a time; a cell step needs FK for every arm (each
with its own robot type and base pose). Stacking the nominal DH tables on a leading arm axis
lets one compiled pass (kin_kernels) serve every arm, which is what lets the env and the FCL
world scale to 64 arms. Same equations as kinematics.chain, checked
against it to 1e-12 m in tests/cells/test_calibration_cell_kinematics.py.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells import kin_kernels
from fleetcal.cells.kinematics import ArmGeometry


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
        self._tab = tuple(
            _f64(v)
            for v in (
                self.sign,
                self.offset,
                self.a,
                self.d,
                self.alpha,
                self.tool,
                self.base_position,
                self.base_rotation,
            )
        )

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    def frames(self, x: np.ndarray, q: np.ndarray) -> StackFrames:
        """All frames for parameters x (A, 39) and joints q (A, N, 6)."""
        return StackFrames(*kin_kernels.frames(*self._tab, _f64(x), _f64(q)))

    def points(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tool points (A, N, 3)."""
        return self.frames(x, q).point

    def jacobian(
        self, x: np.ndarray, q: np.ndarray, skip: int = 0, live: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Identification Jacobian (A, N - skip, 3, 39) of poses q[:, skip:] and the tool
        points (A, N, 3) of all of q: the first `skip` poses only need FK (validation poses
        evaluated in the same pass). live (A, N) bool: only those poses are evaluated, the
        rest read zero (padding that zero weights multiply)."""
        q = _f64(q)
        live = np.ones(q.shape[:2], np.bool_) if live is None else np.asarray(live, np.bool_)
        return kin_kernels.jacobian(*self._tab, _f64(x), q, int(skip), np.ascontiguousarray(live))

    def gauss_newton(
        self,
        x: np.ndarray,
        q: np.ndarray,
        points: np.ndarray,
        weight: np.ndarray,
        mask: np.ndarray,
        diag: np.ndarray,
        validation_q: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Damped GN steps (A, 39) on the masked columns, residual sums of squares (A,),
        weighted point counts (A,) and tool points at validation_q (A, V, 3), in one pass
        (see kin_kernels.gauss_newton)."""
        return kin_kernels.gauss_newton(
            *self._tab,
            _f64(x),
            _f64(q),
            _f64(points),
            _f64(weight),
            np.ascontiguousarray(mask, dtype=np.bool_),
            _f64(diag),
            _f64(validation_q),
        )


def _f64(v: np.ndarray) -> np.ndarray:
    """C-contiguous float64 (what the kernels are compiled for)."""
    return np.ascontiguousarray(v, dtype=np.float64)
