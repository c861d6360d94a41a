"""Elasto-geometric EKF: the EKF's random-walk memory over lm_elastic's model.

The state is the identifiable geometry plus each joint's compliance c and backlash b, with
link angles q - c * tau - b * sign(tau) from the nominal arm's torques at the declared payload
(cells/elastic_states.py). It is the steered filter of the learned calibrator at zero action,
run on its own: the classic the policy starts from and is judged against.

`forget` gives either filter a fading memory: every update moves the covariance that fraction
of the way back to the prior and leaves earlier batches of the re-solve window (1 - forget) of
their weight, so information older than about 1/forget batches is discounted (exponential
forgetting, the recursive-least-squares forgetting factor 1 - forget). It is the policy's
"forget now" held constant, the one-tuning classic a learned steering has to beat.

`thermal` feeds the filter points taken back to the reference temperature by the arm's and
the tracker's temperature readings (policies/thermal_compensation.py); off by default.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.elastic_states import ElasticModel, ElasticPrior
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.steered_ekf import (
    CHI2_3DOF_999,
    FADING_FORGET,
    MHE_TUNING,
    EkfTuning,
    SteeredEKF,
    Steering,
)
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.options import check_options
from fleetcal.policies.thermal_compensation import compensation_for


def build_filter(
    problem: CalibrationProblem,
    tuning: EkfTuning,
    prior: ElasticPrior | None,
) -> SteeredEKF:
    """One arm's steered filter (elastic when prior is given) over the problem's subset."""
    mask = np.zeros((1, N_PARAMS), bool)
    mask[0, problem.identifiable] = True
    elastic = ElasticModel([problem.geom], prior) if prior is not None else None
    return SteeredEKF(
        ArmStack([problem.geom]),
        mask,
        problem.prior_sigma[None],
        problem.trust_region[None],
        np.array([problem.meas_sigma_m]),
        tuning,
        elastic,
    )


class ElasticKalmanCalibrator(Calibrator):
    name = "ekf_elastic"
    default_window = 0  # batches re-solved after each update (0: the plain filter)
    default_forget = 0.0  # fading memory: the fraction forgotten at every update

    def __init__(
        self,
        model_sigma_um: float = 15.0,
        drift_length_um_per_sqrt_h: float = 10.0,
        drift_angle_deg_per_sqrt_h: float = 0.003,
        period_s: float = 60.0,
        gate: float = CHI2_3DOF_999,
        iterations: int = 2,
        compliance_prior: float = 1e-4,
        backlash_prior_arcmin: float = 2.0,
        backlash_drift_arcmin_per_sqrt_h: float = 0.3,
        window: int | None = None,
        forget: float | None = None,
        thermal: bool = False,
        robust_prior: bool = False,
    ) -> None:
        window = self.default_window if window is None else window
        forget = self.default_forget if forget is None else forget
        check_options(self.name, {k: v for k, v in locals().items() if k != "self"})
        self.tuning = EkfTuning(
            model_sigma_um,
            drift_length_um_per_sqrt_h,
            drift_angle_deg_per_sqrt_h,
            period_s,
            gate,
            iterations,
            window,
            forget=float(forget),
            robust_prior=robust_prior,
        )
        self.prior = ElasticPrior(
            compliance_sigma=compliance_prior,
            backlash_sigma_arcmin=backlash_prior_arcmin,
            backlash_drift_arcmin_per_sqrt_h=backlash_drift_arcmin_per_sqrt_h,
        )
        self.thermal = thermal

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        x = super().reset(problem)
        self.ekf = build_filter(problem, self.tuning, self.prior)
        self.compensation = compensation_for(problem, self.thermal)
        return x

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        period = context.period_s if context is not None else self.tuning.period_s
        payload = context.payload_fraction * self.ekf.elastic.rated if context else np.zeros(1)
        comp = self.compensation
        if comp is not None:
            comp.observe(context)
            batches = comp.to_reference(batches, self.ekf.geometric_x[0])
        q, p, w = pad_batches([batches])
        inn = self.ekf.innovations(q, p, w, np.array([period]), np.atleast_1d(payload))
        self.ekf.update(inn, Steering.neutral(1))
        x = self.ekf.geometric_x[0]
        self.x = x.copy() if comp is None else comp.report(x)
        return self.x.copy()

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        q = np.asarray(q, float)
        points = self.ekf.predict(q[None], np.array([payload_kg]))[0]
        if self.compensation is None:
            return points
        return self.compensation.points_now(points, self.ekf.geometric_x[0], q)


class MovingHorizonElasticCalibrator(ElasticKalmanCalibrator):
    """ekf_elastic that re-solves its last 40 batches after each update, relinearised with a
    soft-L1 loss (cells/moving_window.py): lm_elastic's fit over a sliding window, with the
    filter's prior as the arrival cost, at about a quarter of lm_elastic's update time. It is the
    filter the shipped policy steers."""

    name = "mhe_elastic"
    default_window = MHE_TUNING.window


class FadingMovingHorizonCalibrator(MovingHorizonElasticCalibrator):
    """mhe_elastic with a fading memory (`forget` per update, module docstring). The default,
    FADING_FORGET, was chosen on the validation episodes the shipped policy was selected on
    (episodes 0-9 of every suite scenario, never the suite's seeds) by the same score: one
    tuning for every regime, as the policy is one checkpoint for every regime."""

    name = "mhe_fading"
    default_forget = FADING_FORGET
