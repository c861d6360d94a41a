"""Iterative Jacobian refinement (the paper's baseline): one damped Gauss-Newton step per
iteration on the latest batch only, scaled by a fixed gain.

dx = gain * (J^T J + lambda * D)^-1 J^T r, with D the squared inverse prior scale so the
damping treats millimetres and milliradians alike. Defaults (gain 0.35, damping 100) were
chosen by a sweep over gain {0.2, 0.35, 0.5} x damping {1, 10, 100} on the workspace grid of
both robots (4 seeds): the best final error without slowing the first ten iterations.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.policies.base import Calibrator, concat
from fleetcal.policies.options import check_options


class IterativeJacobianCalibrator(Calibrator):
    name = "iterative_jacobian"

    def __init__(self, gain: float = 0.35, damping: float = 100.0) -> None:
        check_options("iterative_jacobian", {"gain": gain, "damping": damping})
        self.gain = gain
        self.damping = damping

    def step(self, q: np.ndarray, points: np.ndarray) -> np.ndarray:
        """The damped Gauss-Newton step from the current estimate (identifiable entries)."""
        pb = self.problem
        r, J = pb.residual_and_jacobian(self.x, q, points)
        w = pb.meas_sigma_m / pb.prior_sigma[pb.identifiable]
        H = J.T @ J + self.damping * np.diag(w**2)
        return np.linalg.solve(H, J.T @ r)

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        q, points = concat(batches)
        if len(q) == 0:
            return self.x.copy()
        x_new = self.x.copy()
        x_new[self.problem.identifiable] += self.gain * self.step(q, points)
        return self._bounded(x_new)
