"""The one interface every calibrator implements, and the problem it is handed.

A calibrator starts from the robot's nominal model (x = 0), receives batches of tracker
measurements (encoder angles + measured points) and returns a new estimate. It never sees the
truth. Every update is bounded by a per-parameter trust region.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from fleetcal.cells.calibration_mdp import AgentModel, IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.kinematics import (
    ArmGeometry,
    ChainState,
    chain,
    chain_jacobian,
    tool_positions,
)
from fleetcal.cells.params import ANGULAR, N_PARAMS
from fleetcal.cells.tracker import TrackerSpec

DEG = np.pi / 180.0


@dataclass(frozen=True)
class CalibrationProblem:
    """What an arm's calibrator knows: its nominal model and which parameters it may estimate."""

    geom: ArmGeometry
    identifiable: np.ndarray  # sorted indices into the 39-vector
    trust_region: np.ndarray  # (39,) max |step| per update
    prior_sigma: np.ndarray  # (39,) datasheet-level prior on |x| (regularises early solves)
    meas_sigma_m: float  # tracker + repeatability, per axis
    tracker: TrackerSpec | None = None  # datasheet noise model (None: isotropic meas_sigma_m)
    scatter_sigma_m: float = 0.0  # datasheet repeatability scatter per axis (RP / 3.6)

    @staticmethod
    def default_trust(length_mm: float = 2.0, angle_deg: float = 0.25) -> np.ndarray:
        return np.where(ANGULAR, angle_deg * DEG, length_mm * 1e-3)

    @staticmethod
    def default_prior(
        length_mm: float = 2.0, angle_deg: float = 0.2, base_mm: float = 10.0, base_deg: float = 1.0
    ) -> np.ndarray:
        p = np.where(ANGULAR, angle_deg * DEG, length_mm * 1e-3)
        p[30:33], p[33:36] = base_mm * 1e-3, base_deg * DEG
        return p

    def agent_model(self) -> AgentModel:
        return AgentModel(
            self.geom, self.identifiable, self.trust_region, self.prior_sigma, self.meas_sigma_m
        )

    def predict(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        return tool_positions(self.geom, x, q)[0]

    def residual_and_jacobian(
        self, x: np.ndarray, q: np.ndarray, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Stacked residual r = measured - predicted (3n,) and J on the identifiable subset."""
        c = chain(self.geom, x, q)
        return self.residual(x, q, points, c), self.jacobian(x, q, c)

    def residual(
        self, x: np.ndarray, q: np.ndarray, points: np.ndarray, c: ChainState | None = None
    ) -> np.ndarray:
        """residual_and_jacobian's r alone (a solver's trial points need no Jacobian); c is
        the chain at (x, q) where the caller has walked it already."""
        c = chain(self.geom, x, q) if c is None else c
        return (points - c.point[0]).reshape(-1)

    def jacobian(self, x: np.ndarray, q: np.ndarray, c: ChainState | None = None) -> np.ndarray:
        """residual_and_jacobian's J alone (c as in residual)."""
        c = chain(self.geom, x, q) if c is None else c
        return chain_jacobian(self.geom, x, q, c)[0].reshape(-1, N_PARAMS)[:, self.identifiable]


def concat(batches: list[MeasurementBatch]) -> tuple[np.ndarray, np.ndarray]:
    if not batches:
        return np.zeros((0, 6)), np.zeros((0, 3))
    return (np.concatenate([b.q for b in batches]), np.concatenate([b.points for b in batches]))


class Calibrator(ABC):
    """Start from nominal; take measurement batches; return the new estimate (39,)."""

    name: str = "calibrator"

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        self.problem = problem
        self.x = np.zeros(N_PARAMS)
        return self.x.copy()

    @abstractmethod
    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        """Consume this iteration's delivered batches (possibly none) and return x.

        context carries the cell's per-iteration facts (iteration, payload, temperature...);
        classic calibrators ignore it, the RL policy observes it."""

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Where this calibrator's model puts the tool for joints q (N, 6) at this payload.

        Geometric calibrators ignore the payload; models with joint elasticity use it."""
        return self.problem.predict(self.x, q)

    def _bounded(self, x_new: np.ndarray) -> np.ndarray:
        """Apply the trust region to the step from the current estimate; returns the new x."""
        tr = self.problem.trust_region
        step = np.clip(x_new - self.x, -tr, tr)
        mask = np.zeros(N_PARAMS, dtype=bool)
        mask[self.problem.identifiable] = True
        self.x = self.x + np.where(mask, step, 0.0)
        return self.x.copy()
