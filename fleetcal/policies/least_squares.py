"""Least-squares calibration: Levenberg-Marquardt over the identifiable subset (scipy).

Each update re-solves over the measurement history (all of it, or a sliding window of
batches), warm-started at the current estimate, with a weak datasheet prior as extra residual
rows so early, under-determined solves stay well posed. `robust: true` switches to a soft-L1
loss (scipy's TRF) so tracker outliers cannot drag the fit. `weighting: tracker` whitens each
point's residual with the tracker datasheet's covariance (radial along the line of sight,
transverse across it, growing with distance, plus repeatability): the efficient estimator, which
isotropic weighting is not (it sits about 1.3x above the Cramér-Rao bound).
"""

from __future__ import annotations

import importlib
from collections import deque

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.information import point_covariances
from fleetcal.cells.kinematics import ChainState, chain
from fleetcal.policies.base import CalibrationProblem, Calibrator, concat
from fleetcal.policies.last_point import LastPoint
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
        weighting: str = "tracker",
        scatter_um: float | None = None,
    ) -> None:
        check_options("lm", {k: v for k, v in locals().items() if k != "self"})
        self.weighting = weighting
        # Repeatability scatter the weighting assumes (None: the datasheet's RP / 3.6).
        self.scatter = None if scatter_um is None else scatter_um * 1e-6
        self.window = window
        self.robust = robust
        self.robust_scale = robust_scale_um * 1e-6
        self.prior_weight = prior_weight
        self.max_nfev = max_nfev

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        importlib.import_module("scipy.optimize")  # loaded here, outside every timed update
        self.history: deque[MeasurementBatch] = deque(maxlen=self.window)
        return super().reset(problem)

    def solve(self, q: np.ndarray, points: np.ndarray, x0: np.ndarray) -> np.ndarray:
        pb = self.problem
        idx = pb.identifiable
        w_prior = self.prior_weight * pb.meas_sigma_m / pb.prior_sigma[idx]
        white = self._whitening(points)

        def full(z: np.ndarray) -> np.ndarray:
            x = x0.copy()
            x[idx] = z
            return x

        def walk(z: np.ndarray) -> tuple[np.ndarray, ChainState]:
            x = full(z)
            return x, chain(pb.geom, x, q)

        at = LastPoint(walk)  # fun and then jac at an accepted point: one chain

        def fun(z: np.ndarray) -> np.ndarray:
            x, c = at(z)
            r = pb.residual(x, q, points, c)
            if white is not None:
                r = np.einsum("nij,nj->ni", white, r.reshape(-1, 3)).reshape(-1)
            return np.concatenate([-r, w_prior * z])

        def jac(z: np.ndarray) -> np.ndarray:
            x, c = at(z)
            J = pb.jacobian(x, q, c)
            if white is not None:
                J = np.einsum("nij,njp->nip", white, J.reshape(-1, 3, J.shape[1]))
                J = J.reshape(-1, J.shape[2])
            return np.vstack([J, np.diag(w_prior)])

        from scipy.optimize import least_squares  # slow to import: reset() loads it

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

    def _whitening(self, points: np.ndarray) -> np.ndarray | None:
        """Per point W (N, 3, 3) with W Sigma W^T = meas_sigma^2 I, from the measured points
        (the tracker knows its own line of sight); None for isotropic weighting."""
        pb = self.problem
        if self.weighting != "tracker" or pb.tracker is None:
            return None
        scatter = pb.scatter_sigma_m if self.scatter is None else self.scatter
        cov = point_covariances(points, pb.tracker, scatter)
        chol = np.linalg.cholesky(np.linalg.inv(cov))  # inv(Sigma) = L L^T
        return np.swapaxes(chol, 1, 2) * pb.meas_sigma_m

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
