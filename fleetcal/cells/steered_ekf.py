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
  forget      fraction of the way the covariance is reset to its prior, now ("forget now");
              the re-solve window's earlier batches keep (1 - forget) of their weight
  forget_down fraction of the tuning's own fading memory (EkfTuning.forget, a forget applied
              at every update) withheld now: with a base b, up u and down d the update
              forgets beta = b (1 - d) + (1 - b) u, i.e. 1 - beta = (1 - b)(1 - u) when d = 0,
              so a policy can both forget more than the base and hold its memory longer;
              with b = 0 it is u exactly, whatever d
  window      fraction of the tuning's re-solve window used now (cells/moving_window.py)

The window re-solve relinearises the last L batches at the current state (Gauss-Newton on
the MAP problem whose prior is the filter's before the window), which a one-pass filter never
does: over the whole history with no process noise it is the batch MAP estimate
(tests/cells/test_moving_window.py).

With an ElasticModel (cells/elastic_states.py) each arm's state also carries its joint
compliance and backlash (51 slots instead of 39): the elasto-geometric filter, lm_elastic's
model with a Kalman memory. Without one it is exactly the geometric EKF above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.elastic_kernels import scaled_and_weighted
from fleetcal.cells.elastic_states import N_ELASTIC, ElasticModel
from fleetcal.cells.moving_window import MovingWindow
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
    window: int = 0  # batches re-solved after each update (0: the plain filter)
    window_robust_um: float = 60.0  # soft-L1 scale of the re-solve (lm_elastic's)
    forget: float = 0.0  # fading memory: fraction forgotten at every update (0: none)
    # The re-solve's prior under the data's soft-L1 loss too, as lm_elastic's prior rows are:
    # a parameter several prior sigmas out (absorbing an unmodelled effect) costs less.
    robust_prior: bool = False


ELASTIC_TUNING = EkfTuning(model_sigma_um=15.0)  # ekf_elastic's defaults (policies/options.py)
MHE_TUNING = EkfTuning(model_sigma_um=15.0, window=40)  # mhe_elastic's (policies/options.py)
#: mhe_fading's fraction forgotten per update, chosen on validation episodes (docs/benchmarks.md)
FADING_FORGET = 0.15
FADING_TUNING = EkfTuning(model_sigma_um=15.0, window=40, forget=FADING_FORGET)
#: The filters a policy can steer, by calibrator kind: their default tuning and whether they
#: carry the elastic states.
ESTIMATORS: dict[str, tuple[EkfTuning, bool]] = {
    "ekf": (EkfTuning(), False),
    "ekf_elastic": (ELASTIC_TUNING, True),
    "mhe_elastic": (MHE_TUNING, True),
    "mhe_fading": (FADING_TUNING, True),
}


@dataclass
class Steering:
    """Per-arm steering (B,) arrays; `neutral(B)` is the default EKF."""

    q_scale: np.ndarray
    gate_scale: np.ndarray
    gain: np.ndarray
    forget: np.ndarray
    window_scale: np.ndarray | None = None  # fraction of the tuning's window re-solved (None: 1)
    forget_down: np.ndarray | None = None  # fraction of the tuning's fading withheld (None: 0)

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
        self.window = MovingWindow(B, tuning.window)

    @property
    def batch(self) -> int:
        return self.x.shape[0]

    @property
    def geometric_x(self) -> np.ndarray:
        return self.x[:, :N_PARAMS]

    def _jacobian(
        self,
        x: np.ndarray,
        q: np.ndarray,
        tau: np.ndarray | None = None,
        live: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """J (B, M, 3, n) and predicted points (B, M, 3) at states x (B, n), joints q (and
        the elastic states' torques tau, default: this batch's); where live (B, M) is given,
        only those points are evaluated and the rest read zero."""
        if self.elastic is None:
            return self.stack.jacobian(x, q, live=live)
        tau = self._tau if tau is None else tau
        ql = self.elastic.link_angles(q, tau, x)
        J, pred = self.stack.jacobian(x[:, :N_PARAMS], ql, live=live)
        return self.elastic.with_columns(J, tau, live), pred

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
        B = inn.w.shape[0]
        beta = self._forget(steer)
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
            self._remember(inn.w, P, steer, inn.dt_ratio, beta)
            return np.full(B, np.nan)
        neutral_gate = np.all(steer.gate_scale == 1.0) and np.all(steer.q_scale == 1.0)
        d2 = inn.d2 if neutral_gate and not np.any(beta > 0) else self._nis(inn.r, inn.J, P, inn.w)
        gate = self.tuning.gate * np.asarray(steer.gate_scale, float)
        keep = (d2 < gate[:, None]) & (inn.w > 0)
        active = keep.any(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            accepted = np.where(measured, keep.sum(axis=1) / inn.n_points, np.nan)
        wk = keep.astype(float)
        self._remember(inn.w, P, steer, inn.dt_ratio, beta)
        x_prior = self.x.copy()
        if np.any(active):
            self._correct(inn, P, wk, active, steer)
        # The window re-solve weighs every point again, gated or not: after a bad batch has
        # pushed the estimate where the gate rejects everything, it is how the fit gets back.
        L = np.where(measured, self._window_lengths(steer), 0)
        if np.any(L > 0):
            gain = np.asarray(steer.gain, float)
            move = np.where(self.mask, gain[:, None] * (self._resolve(L) - x_prior), 0.0)
            move = np.clip(move, -self.trust, self.trust)
            self.x = np.where((L > 0)[:, None], x_prior + move, self.x)
        return accepted

    def _correct(
        self, inn: Innovations, P: np.ndarray, wk: np.ndarray, active: np.ndarray, steer: Steering
    ) -> None:
        """The iterated EKF correction of the gated points wk (B, M); moves x and P."""
        B, M = inn.w.shape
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

    def _forget(self, steer: Steering) -> np.ndarray:
        """This update's forget fraction (B,): the steering's, around the tuning's fading."""
        up = np.broadcast_to(np.asarray(steer.forget, float), (self.batch,))
        base = self.tuning.forget
        if base == 0.0:
            return up
        down = 0.0 if steer.forget_down is None else np.asarray(steer.forget_down, float)
        return base * (1.0 - down) + (1.0 - base) * up

    # ---- the moving window -----------------------------------------------------------------
    def _remember(
        self,
        weight: np.ndarray,
        P_prior: np.ndarray,
        steer: Steering,
        dt_ratio: np.ndarray,
        forget: np.ndarray,
    ) -> None:
        """Keep this batch (its points, torques and the prior it met) for re-solves."""
        if self.window.capacity <= 0:
            return
        inflation = np.asarray(steer.q_scale, float) * dt_ratio
        self.window.push(
            self._q, self._points, weight, self._tau, self.x, P_prior, inflation, forget
        )

    def _window_lengths(self, steer: Steering) -> np.ndarray:
        """Batches each arm re-solves now (B,): the tuning's window times the steering's
        fraction (at least 1), at most what the window holds of this episode."""
        if self.window.capacity <= 0 or self.tuning.window <= 0:
            return np.zeros(self.batch, int)
        scale = 1.0 if steer.window_scale is None else np.asarray(steer.window_scale, float)
        L = np.clip(np.round(self.tuning.window * scale), 1, self.window.capacity).astype(int)
        return np.minimum(np.broadcast_to(L, (self.batch,)), self.window.count)

    def _resolve(self, L: np.ndarray) -> np.ndarray:
        """Re-solve each arm's last L batches at once, relinearised (Gauss-Newton), with the
        filter's prior before the window as the arrival cost: the filter's memory of old data,
        and a nonlinear fit of the recent data that a one-pass linearisation leaves behind."""
        q, pts, w, fade, tau, x_a, P_a = self.window.problem(L, self.Q, self.P0)
        # The MAP normal equations (P_a^-1 + J'J/R) dx = J'r/R - P_a^-1 (x - x_a), multiplied
        # through by P_a so that the (often nearly singular) prior is never inverted; in the
        # prior's scale for conditioning.
        sigma0 = np.sqrt(np.where(self.mask, np.diagonal(self.P0, axis1=1, axis2=2), 1.0))
        Ps = P_a / (sigma0[:, :, None] * sigma0[:, None, :])
        eye = np.eye(self.n)
        robust = self.tuning.window_robust_um * 1e-6
        x = self.x.copy()
        # The padding of short batches and the batches beyond a row's L weigh zero: their
        # rows are left at zero, which changes no sum (they multiply zero weights).
        live = w > 0
        for _ in range(max(self.tuning.iterations, 1)):
            J, pred = self._jacobian(x, q, tau, live)
            r = (pts - pred) * w[:, :, None]
            # Robust (soft-L1) weights at the current state, as lm_elastic's loss: a point the
            # gate rejected during a transient is weighed again now, an outlier stays down.
            wr = fade * w / np.sqrt(1.0 + (r**2).sum(axis=2) / robust**2)
            Js, Jw = scaled_and_weighted(J, self.mask * sigma0, wr)
            B = Js.shape[0]
            Jt = np.swapaxes(Jw.reshape(B, -1, self.n), 1, 2)
            H = (Jt @ Js.reshape(B, -1, self.n)) / self.r_var[:, None, None]
            g = (Jt @ r.reshape(B, -1, 1))[:, :, 0] / self.r_var[:, None]
            Pw = self._robust_prior(Ps, x, x_a, sigma0, robust) if self.tuning.robust_prior else Ps
            rhs = np.einsum("bij,bj->bi", Pw, g) - (x - x_a) / sigma0
            dxs = np.linalg.solve(eye + Pw @ H, rhs[:, :, None])[:, :, 0]
            dx = np.where(self.mask, dxs * sigma0, 0.0)
            x = np.where((L > 0)[:, None], x + dx, x)
        return x

    def _robust_prior(
        self, Ps: np.ndarray, x: np.ndarray, x_a: np.ndarray, sigma0: np.ndarray, robust: float
    ) -> np.ndarray:
        """The scaled prior covariance (B, n, n) under soft-L1 weights v = (1 + z)^-1/2 per
        parameter, z = (its prior residual sqrt(R) (x - x_a) / sigma0 over the robust scale)^2:
        the precision S Ps^-1 S with S = diag(sqrt v), so its inverse Ps / (sqrt v sqrt v')."""
        d = np.where(self.mask, (x - x_a) / sigma0, 0.0)
        root_v = (1.0 + self.r_var[:, None] * d**2 / robust**2) ** -0.25
        return Ps / (root_v[:, :, None] * root_v[:, None, :])

    def adopt(self, old: SteeredEKF, keep: np.ndarray) -> None:
        """Carry rows `keep` of a filter over the same rows (their state, covariance and
        window); the other rows stay fresh."""
        self.x[keep], self.P[keep] = old.x[keep], old.P[keep]
        self.window.adopt(old.window, keep)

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
