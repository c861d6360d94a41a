"""Extended Kalman filters for a batch of arms whose tuning a policy steers every iteration.

The filter is policies/kalman.py's (random-walk process model, per-point chi-square gate on
the prior innovation, iterated EKF, trust-region shrink of the gain, Joseph-form covariance),
written in the padded 39-slot layout over a leading batch axis: non-identifiable slots carry
zero covariance, so they never move, and one call updates every arm of every cell (one
compiled Jacobian pass, one batched solve). At neutral steering each arm's update equals
KalmanCalibrator's to rounding (tests/cells/test_steered_ekf.py).

An update is two calls, so a policy can look at the new batch before it steers:
`innovations` (the batch against the default-propagated prior: residual, per-point NIS) and
`update` (the steered correction). Steering, per arm:

  q_scale     process-noise multiplier (forgetting: > 1 tracks faster, < 1 averages longer)
  gate_scale  chi-square gate multiplier
  gain        multiplier on the Kalman gain, before the trust-region shrink
  forget      fraction of the way the covariance is reset to its prior, now ("forget now")

With an ElasticModel (cells/elastic_states.py) each arm's state also carries its joint
compliance and backlash (51 slots instead of 39): the elasto-geometric filter, lm_elastic's
model with a Kalman memory. Without one it is exactly the geometric EKF above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.elastic_states import N_ELASTIC, ElasticModel
from fleetcal.cells.params import ANGULAR, N_PARAMS

DEG = np.pi / 180.0
CHI2_3DOF_999 = 16.27


@dataclass(frozen=True)
class EkfTuning:
    """KalmanCalibrator's defaults (policies/kalman.py); the agreement test keeps them equal."""

    model_sigma_um: float = 40.0
    drift_length_um_per_sqrt_h: float = 10.0
    drift_angle_deg_per_sqrt_h: float = 0.003
    period_s: float = 60.0
    gate: float = CHI2_3DOF_999
    iterations: int = 2


ELASTIC_TUNING = EkfTuning(model_sigma_um=15.0)  # ekf_elastic's defaults (policies/options.py)


@dataclass
class Steering:
    """Per-arm steering (B,) arrays; `neutral(B)` is the default EKF."""

    q_scale: np.ndarray
    gate_scale: np.ndarray
    gain: np.ndarray
    forget: np.ndarray

    @staticmethod
    def neutral(n: int) -> Steering:
        return Steering(np.ones(n), np.ones(n), np.ones(n), np.zeros(n))


@dataclass
class Innovations:
    """A batch against the prior: r (B, M, 3) measured - predicted, J (B, M, 3, 39), point
    weights w (B, M) in {0, 1}, default-gate NIS d2 (B, M) and the predicted covariance P_pred
    (B, 39, 39) = P + Q dt (what the default filter would gate with)."""

    r: np.ndarray
    J: np.ndarray
    w: np.ndarray
    d2: np.ndarray
    dt_ratio: np.ndarray

    @property
    def n_points(self) -> np.ndarray:
        return self.w.sum(axis=1)

    def residual_mm(self) -> np.ndarray:
        """RMS point residual at the prior (B,), NaN where nothing was measured."""
        sq = (self.r**2).sum(axis=2) * self.w
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.sqrt(sq.sum(axis=1) / self.n_points) * 1e3


class SteeredEKF:
    """B filters; x (B, n), P (B, n, n), n = 39 (geometric) or 51 (elastic), all in the full
    parameter layout; x[:, :39] is the geometric estimate."""

    def __init__(
        self,
        stack: ArmStack,
        mask: np.ndarray,
        prior_sigma: np.ndarray,
        trust: np.ndarray,
        meas_sigma_m: np.ndarray,
        tuning: EkfTuning = EkfTuning(),
        elastic: ElasticModel | None = None,
    ) -> None:
        self.stack, self.tuning, self.elastic = stack, tuning, elastic
        mask, prior_sigma = np.asarray(mask, bool), np.asarray(prior_sigma, float)
        trust = np.asarray(trust, float)
        B = mask.shape[0]
        rate = np.where(ANGULAR, tuning.drift_angle_deg_per_sqrt_h * DEG, 0.0) + np.where(
            ANGULAR, 0.0, tuning.drift_length_um_per_sqrt_h * 1e-6
        )
        if elastic is not None:
            el_sigma = np.broadcast_to(elastic.prior.sigma(), (B, N_ELASTIC))
            mask = np.concatenate([mask, np.ones((B, N_ELASTIC), bool)], axis=1)
            prior_sigma = np.concatenate([prior_sigma, el_sigma], axis=1)
            trust = np.concatenate([trust, el_sigma], axis=1)
            rate = np.concatenate([rate, elastic.prior.drift_per_sqrt_h()])
        self.n = mask.shape[1]
        self.mask, self.trust = mask, trust
        self.x = np.zeros((B, self.n))
        var0 = np.where(self.mask, prior_sigma**2, 0.0)
        self.P0 = var0[:, :, None] * np.eye(self.n)
        self.P = self.P0.copy()
        q_diag = np.where(self.mask, rate**2 * tuning.period_s / 3600.0, 0.0)
        self.Q = q_diag[:, :, None] * np.eye(self.n)
        self.payload_kg = np.zeros(B)
        self._tau: np.ndarray | None = None
        model_sigma = tuning.model_sigma_um * 1e-6
        self.r_var = np.asarray(meas_sigma_m, float) ** 2 + model_sigma**2

    @property
    def batch(self) -> int:
        return self.x.shape[0]

    @property
    def geometric_x(self) -> np.ndarray:
        return self.x[:, :N_PARAMS]

    def _jacobian(self, x: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J (B, M, 3, n) and predicted points (B, M, 3) at states x (B, n), joints q."""
        if self.elastic is None:
            return self.stack.jacobian(x, q)
        ql = self.elastic.link_angles(q, self._tau, x)
        J, pred = self.stack.jacobian(x[:, :N_PARAMS], ql)
        return np.concatenate([J, self.elastic.columns(J, self._tau)], axis=-1), pred

    def innovations(
        self,
        q: np.ndarray,
        points: np.ndarray,
        weight: np.ndarray,
        dt_s: np.ndarray,
        payload_kg: np.ndarray | None = None,
    ) -> Innovations:
        """Residuals, Jacobians and the default-gate NIS of the padded batch (q (B, M, 6),
        points (B, M, 3), weight (B, M)) at the current estimate; payload_kg (B,) is the
        declared payload (used by the elastic states' torques only)."""
        dt_ratio = np.asarray(dt_s, float) / self.tuning.period_s
        self._q, self._points = q, points  # what `update` relinearises on
        if payload_kg is not None:
            self.payload_kg = np.asarray(payload_kg, float)
        if self.elastic is not None:
            self._tau = self.elastic.torques(q, self.payload_kg)
        J, pred = self._jacobian(self.x, q)
        w = np.asarray(weight, float)
        r = (points - pred) * w[:, :, None]
        J = J * (w[:, :, None, None] * self.mask[:, None, None, :])
        P_pred = self.P + self.Q * dt_ratio[:, None, None]
        return Innovations(r, J, w, self._nis(r, J, P_pred, w), dt_ratio)

    def _nis(self, r: np.ndarray, J: np.ndarray, P: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Per-point r^T S^-1 r with S = J P J^T + R (3 x 3 per point); 0 on padding."""
        S3 = J @ P[:, None] @ np.swapaxes(J, 2, 3) + self.r_var[:, None, None, None] * np.eye(3)
        d2 = np.einsum("bni,bnij,bnj->bn", r, np.linalg.inv(S3), r)
        return d2 * w

    def update(self, inn: Innovations, steer: Steering) -> np.ndarray:
        """The steered correction; returns the accepted-point fraction of each arm (B,)
        (NaN where nothing was measured) and moves x, P."""
        B, M = inn.w.shape
        beta = np.asarray(steer.forget, float)
        P = self.P
        if np.any(beta > 0):
            P = np.where((beta > 0)[:, None, None], P + beta[:, None, None] * (self.P0 - P), P)
        P = (
            P
            + (self.Q * np.asarray(steer.q_scale, float)[:, None, None])
            * inn.dt_ratio[:, None, None]
        )
        self.P = P
        measured = inn.n_points > 0
        if not np.any(measured):
            return np.full(B, np.nan)
        neutral_gate = np.all(steer.gate_scale == 1.0) and np.all(steer.q_scale == 1.0)
        d2 = inn.d2 if neutral_gate and not np.any(beta > 0) else self._nis(inn.r, inn.J, P, inn.w)
        gate = self.tuning.gate * np.asarray(steer.gate_scale, float)
        keep = (d2 < gate[:, None]) & (inn.w > 0)
        active = keep.any(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            accepted = np.where(measured, keep.sum(axis=1) / inn.n_points, np.nan)
        if not np.any(active):
            return accepted
        wk = keep.astype(float)
        x_prior = self.x.copy()
        x_it = self.x.copy()
        eye_rows = np.eye(3 * M)
        r = (inn.r * wk[:, :, None]).reshape(B, 3 * M)
        H = (inn.J * wk[:, :, None, None]).reshape(B, 3 * M, self.n)
        K = np.zeros((B, self.n, 3 * M))
        for it in range(self.tuning.iterations):
            if it > 0:
                Jn, pred = self._jacobian(x_it, self._q)
                r = ((self._points - pred) * wk[:, :, None]).reshape(B, 3 * M)
                H = (Jn * (wk[:, :, None, None] * self.mask[:, None, None, :])).reshape(
                    B, 3 * M, self.n
                )
            innov = r + np.einsum("bij,bj->bi", H, x_it - x_prior)
            HP = H @ P
            S = HP @ np.swapaxes(H, 1, 2) + self.r_var[:, None, None] * eye_rows
            K = np.swapaxes(np.linalg.solve(S, HP), 1, 2)
            x_it = np.where(active[:, None], x_prior + np.einsum("bij,bj->bi", K, innov), x_prior)
        gain = np.asarray(steer.gain, float)
        step = gain[:, None] * (x_it - x_prior)
        ratio = np.where(self.mask, self.trust / np.maximum(np.abs(step), 1e-300), np.inf).min(
            axis=1
        )
        shrink = np.minimum(1.0, ratio)
        K = np.where(active[:, None, None], (gain * shrink)[:, None, None] * K, 0.0)
        I_KH = np.eye(self.n) - K @ H
        self.P = I_KH @ P @ np.swapaxes(I_KH, 1, 2) + self.r_var[:, None, None] * (
            K @ np.swapaxes(K, 1, 2)
        )
        x_new = x_prior + np.where(active[:, None], shrink[:, None] * step, 0.0)
        bounded = np.clip(x_new - self.x, -self.trust, self.trust)
        self.x = self.x + np.where(self.mask, bounded, 0.0)
        return accepted

    def std_ratio(self) -> np.ndarray:
        """Posterior / prior std per slot (B, n), 0 on masked-out slots."""
        var = np.diagonal(self.P, axis1=1, axis2=2)
        var0 = np.diagonal(self.P0, axis1=1, axis2=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.mask, np.sqrt(np.maximum(var, 0.0) / var0), 0.0)

    def predict(self, q: np.ndarray, payload_kg: np.ndarray | None = None) -> np.ndarray:
        """Tool points (B, N, 3) of the current estimates at joints q (B, N, 6) (and, for the
        elastic states, the declared payload (B,) kg; default: the last batch's)."""
        if self.elastic is None:
            return self.stack.points(self.x, q)
        payload = self.payload_kg if payload_kg is None else np.asarray(payload_kg, float)
        # The env scores the same validation poses twice per step (after the update and at
        # the next observation): their torques depend on q and the payload only.
        key = (q, payload.tobytes())
        memo = getattr(self, "_predict_memo", None)
        if memo is not None and memo[0][0] is q and memo[0][1] == key[1]:
            tau = memo[1]
        else:
            tau = self.elastic.torques(q, payload)
            self._predict_memo = (key, tau)
        return self.stack.points(self.x[:, :N_PARAMS], self.elastic.link_angles(q, tau, self.x))
