"""Least-squares calibration: Levenberg-Marquardt over the identifiable subset (scipy).

Each update re-solves over the measurement history (all of it, or a sliding window of
batches), warm-started at the current estimate, with a weak datasheet prior as extra residual
rows so early, under-determined solves stay well posed. `robust: true` switches to a soft-L1
loss (scipy's TRF) so tracker outliers cannot drag the fit.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.optimize import least_squares

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.policies.base import CalibrationProblem, Calibrator, concat
from fleetcal.policies.options import check_options


class LeastSquaresCalibrator(Calibrator):
    name = "lm"

    def __init__(
        self,
        window: int | None = None,
        robust: bool = True,
        robust_scale_um: float = 60.0,
        prior_weight: float = 1.0,
        max_nfev: int = 30,
    ) -> None:
        check_options("lm", {k: v for k, v in locals().items() if k != "self"})
        self.window = window
        self.robust = robust
        self.robust_scale = robust_scale_um * 1e-6
        self.prior_weight = prior_weight
        self.max_nfev = max_nfev

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        self.history: deque[MeasurementBatch] = deque(maxlen=self.window)
        return super().reset(problem)

    def solve(self, q: np.ndarray, points: np.ndarray, x0: np.ndarray) -> np.ndarray:
        pb = self.problem
        idx = pb.identifiable
        w_prior = self.prior_weight * pb.meas_sigma_m / pb.prior_sigma[idx]

        def full(z: np.ndarray) -> np.ndarray:
            x = x0.copy()
            x[idx] = z
            return x

        def fun(z: np.ndarray) -> np.ndarray:
            r, _ = pb.residual_and_jacobian(full(z), q, points)
            return np.concatenate([-r, w_prior * z])

        def jac(z: np.ndarray) -> np.ndarray:
            _, J = pb.residual_and_jacobian(full(z), q, points)
            return np.vstack([J, np.diag(w_prior)])

        z0 = x0[idx]
        scale = pb.prior_sigma[idx]
        if self.robust:
            res = least_squares(
                fun,
                z0,
                jac=jac,
                method="trf",
                loss="soft_l1",
                f_scale=self.robust_scale,
                x_scale=scale,
                max_nfev=self.max_nfev,
            )
        else:
            res = least_squares(
                fun, z0, jac=jac, method="lm", x_scale=scale, max_nfev=self.max_nfev * len(z0)
            )
        return full(res.x)

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        for b in batches:
            if len(b):
                self.history.append(b)
        q, points = concat(list(self.history))
        if len(q) == 0:
            return self.x.copy()
        return self._bounded(self.solve(q, points, self.x))
