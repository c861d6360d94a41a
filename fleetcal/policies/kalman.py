"""Extended Kalman filter over the identifiable parameters with a random-walk process model:
the classic drift tracker.

x_k = x_{k-1} + w, w ~ N(0, Q dt) with Q from `drift_*_per_sqrt_h`; z = FK(x, q) + v,
v ~ N(0, R), R = meas_sigma^2 I (tracker + repeatability, inflated by `model_sigma_um` for the
unmodelled compliance and backlash). Points whose normalised innovation exceeds the chi-square
gate are rejected as outliers. Joseph-form covariance update; the trust region scales the gain.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.params import ANGULAR
from fleetcal.policies.base import DEG, CalibrationProblem, Calibrator, concat
from fleetcal.policies.options import check_options

CHI2_3DOF_999 = 16.27


class KalmanCalibrator(Calibrator):
    name = "ekf"

    def __init__(
        self,
        model_sigma_um: float = 40.0,
        drift_length_um_per_sqrt_h: float = 10.0,
        drift_angle_deg_per_sqrt_h: float = 0.003,
        period_s: float = 60.0,  # fallback when no context says
        gate: float = CHI2_3DOF_999,
        iterations: int = 2,
    ) -> None:
        check_options("ekf", {k: v for k, v in locals().items() if k != "self"})
        self.model_sigma = model_sigma_um * 1e-6
        self.q_len = drift_length_um_per_sqrt_h * 1e-6
        self.q_ang = drift_angle_deg_per_sqrt_h * DEG
        self.period_s = period_s
        self.gate = gate
        self.iterations = iterations

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        x = super().reset(problem)
        idx = problem.identifiable
        self.P = np.diag(problem.prior_sigma[idx] ** 2)
        rate = np.where(ANGULAR[idx], self.q_ang, self.q_len)
        self.Q = np.diag(rate**2 * self.period_s / 3600.0)
        self.r_var = problem.meas_sigma_m**2 + self.model_sigma**2
        return x

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        # Random walk over the time actually elapsed (the cell tells it; else period_s).
        dt = context.period_s if context is not None else self.period_s
        self.P = self.P + self.Q * (dt / self.period_s)
        q, points = concat(batches)
        if len(q) == 0:
            return self.x.copy()
        pb, idx = self.problem, self.problem.identifiable
        # Gate outliers point by point on the prior innovation.
        r, J = pb.residual_and_jacobian(self.x, q, points)
        r3, J3 = r.reshape(-1, 3), J.reshape(-1, 3, len(idx))
        S3 = J3 @ self.P @ np.swapaxes(J3, 1, 2) + self.r_var * np.eye(3)
        d2 = np.einsum("ni,nij,nj->n", r3, np.linalg.inv(S3), r3)
        keep = d2 < self.gate
        if not np.any(keep):
            return self.x.copy()
        q, points = q[keep], points[keep]
        # Iterated EKF: relinearise around the updated estimate (Gauss-Newton on the MAP cost).
        x_prior = self.x[idx].copy()
        x_it = self.x.copy()
        for _ in range(self.iterations):
            r, H = pb.residual_and_jacobian(x_it, q, points)
            innov = r + H @ (x_it[idx] - x_prior)
            S = H @ self.P @ H.T + self.r_var * np.eye(len(r))
            K = np.linalg.solve(S, H @ self.P).T
            x_it = x_it.copy()
            x_it[idx] = x_prior + K @ innov
        # Trust region: shrink the whole gain uniformly so no parameter steps further than its
        # bound; Joseph form keeps P honest for the reduced (sub-optimal) gain.
        step = x_it[idx] - x_prior
        tr = pb.trust_region[idx]
        shrink = float(min(1.0, np.min(tr / np.maximum(np.abs(step), 1e-300))))
        K = shrink * K
        I_KH = np.eye(len(idx)) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + self.r_var * K @ K.T
        x_new = self.x.copy()
        x_new[idx] = x_prior + shrink * step
        return self._bounded(x_new)
