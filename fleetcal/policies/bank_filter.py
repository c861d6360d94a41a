"""The memory bank's members as the rows of one steered filter.

Every member is the same mhe_elastic filter on the same arm and batches; only its forget
differs. Run one by one, the bank pays four passes of Python and small numpy calls per
update; as the rows of one SteeredEKF (per-row forget in the steering) it pays one, with the
same arithmetic on every row, so each member's estimate is what it would be on its own
(tests/policies/test_bank_filter.py checks it bitwise against separate filters).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.elastic_states import ElasticModel, ElasticPrior
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.steered_ekf import EkfTuning, SteeredEKF, Steering
from fleetcal.policies.base import CalibrationProblem


class BankFilter:
    """One row per forget: x (M, 39) geometric estimates, predict per row or for all."""

    def __init__(
        self,
        problem: CalibrationProblem,
        forgets: Sequence[float],
        tuning: EkfTuning,
        prior: ElasticPrior,
    ) -> None:
        M = len(forgets)
        mask = np.zeros((M, N_PARAMS), bool)
        mask[:, problem.identifiable] = True
        geoms = [problem.geom] * M
        # The rows' own fading comes in through the steering's forget, which equals the
        # tuning's forget exactly when the tuning's is 0 (SteeredEKF._forget).
        self.tuning = replace(tuning, forget=0.0)
        self.ekf = SteeredEKF(
            ArmStack(geoms),
            mask,
            np.repeat(problem.prior_sigma[None], M, axis=0),
            np.repeat(problem.trust_region[None], M, axis=0),
            np.full(M, problem.meas_sigma_m),
            self.tuning,
            ElasticModel(geoms, prior),
        )
        self.steer = Steering(np.ones(M), np.ones(M), np.ones(M), np.asarray(forgets, float))
        # One arm's kinematics and torques: predicting one row, or all rows at one torque.
        self._stack1 = ArmStack([problem.geom])
        self._elastic1 = ElasticModel([problem.geom], prior)
        self._memo: tuple[np.ndarray, bytes, np.ndarray] | None = None
        self.rows = M

    @property
    def x(self) -> np.ndarray:
        """The members' geometric estimates (M, 39)."""
        return self.ekf.geometric_x

    @property
    def rated_kg(self) -> float:
        return float(self._elastic1.rated[0])

    def update(self, batches: list[MeasurementBatch], context: IterationContext | None) -> None:
        """Every member takes this iteration's batches (mhe_elastic's update, per row)."""
        period = context.period_s if context is not None else self.tuning.period_s
        payload = (
            context.payload_fraction * self.ekf.elastic.rated
            if context is not None
            else np.zeros(self.rows)
        )
        q, p, w = (np.repeat(a, self.rows, axis=0) for a in pad_batches([batches]))
        inn = self.ekf.innovations(q, p, w, np.full(self.rows, period), payload)
        self.ekf.update(inn, self.steer)

    def _torques(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        """One arm's torques (1, N, 6) at joints q (N, 6); the env asks for the validation
        poses twice per step, so the last call is kept."""
        key = np.float64(payload_kg).tobytes()
        if self._memo is not None and self._memo[0] is q and self._memo[1] == key:
            return self._memo[2]
        tau = self._elastic1.torques(q[None], np.array([payload_kg]))
        self._memo = (q, key, tau)
        return tau

    def predict(self, row: int, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Tool points (N, 3) of member `row` at joints q (N, 6)."""
        return self.predict_state(self.ekf.x[row], q, payload_kg)

    def predict_state(self, z: np.ndarray, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Tool points (N, 3) at joints q (N, 6) of a filter state z (a row of ekf.x: the
        geometric parameters, then the elastic ones)."""
        q = np.asarray(q, float)
        return self.predict_state_at(z, q, self._torques(q, payload_kg))

    def torques(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        """One arm's nominal torques (1, N, 6) at joints q (N, 6): they depend on the poses
        and the payload only, so a caller refitting a state to the same poses keeps them
        (the batch's were just computed to score the members: the memo has them)."""
        return self._torques(np.asarray(q, float), payload_kg)

    def predict_state_at(self, z: np.ndarray, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """predict_state with the torques tau (1, N, 6) given."""
        angles = self._elastic1.link_angles(q[None], tau, z[None])
        return self._stack1.points(z[None, :N_PARAMS], angles)[0]

    def predict_all(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Tool points (M, N, 3) of every member at joints q (N, 6)."""
        q = np.asarray(q, float)
        tau = np.repeat(self._torques(q, payload_kg), self.rows, axis=0)
        qs = np.repeat(q[None], self.rows, axis=0)
        angles = self.ekf.elastic.link_angles(qs, tau, self.ekf.x)
        return self.ekf.stack.points(self.ekf.x[:, :N_PARAMS], angles)
