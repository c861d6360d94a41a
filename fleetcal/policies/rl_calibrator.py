"""The trained policy as a calibrator: `kind: rl` in a scenario's calibrator list.

Each arm runs the steered EKF (cells/steered_ekf.py). Every update builds the observation
with steered_mdp.FeatureState from this iteration's batch at the prior (exactly as the training
env does), runs the actor deterministically (the Gaussian's mean, float32 numpy), and lets the
action steer the filter's update of that batch. With a policy that outputs zero the calibrator
is the default EKF (tests/policies/test_rl_calibrator.py).

Neighbour features need the cell's other arms: calibrators of one cell that are linked with
`link_cell` share a board on which each posts its batch statistics; without a link (or when the
policy was trained without them) the neighbour block is zero, as for a single arm.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.steered_ekf import SteeredEKF
from fleetcal.cells.steered_mdp import ACTION_DIM, FeatureState, context_arrays, steering
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.policy_checkpoint import NumpyActor, load_actor, shipped_checkpoint

_CACHE: dict[Path, tuple[NumpyActor, dict[str, Any]]] = {}


def cached_actor(path: Path) -> tuple[NumpyActor, dict[str, Any]]:
    """Load a checkpoint once per process: every arm of every episode shares the same net."""
    key = path.resolve()
    if key not in _CACHE:
        policy, meta = load_actor(key)
        _CACHE[key] = (NumpyActor(policy, str(meta["activation"])), meta)
    return _CACHE[key]


class RLCalibrator(Calibrator):
    name = "rl"

    def __init__(self, checkpoint: str | None = None) -> None:
        self.checkpoint = Path(checkpoint) if checkpoint else shipped_checkpoint()
        self.policy, self.metadata = cached_actor(self.checkpoint)

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        x = super().reset(problem)
        mask = np.zeros((1, len(x)), bool)
        mask[0, problem.identifiable] = True
        self.ekf = SteeredEKF(
            ArmStack([problem.geom]),
            mask,
            problem.prior_sigma[None],
            problem.trust_region[None],
            np.array([problem.meas_sigma_m]),
        )
        self.features = FeatureState(1)
        self.last_action = np.zeros(ACTION_DIM)
        self.k = 0
        return x

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the policy's mean) for observations (n, OBS_DIM)."""
        return self.policy(obs).astype(float)

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        ctx = context if context is not None else IterationContext(iteration=self.k, horizon=0)
        q, p, w = pad_batches([batches])
        inn = self.ekf.innovations(q, p, w, np.array([ctx.period_s]))
        obs = self.features.observe(inn, self.ekf, context_arrays([ctx]), None)
        action = self.act(obs)
        x_before = self.ekf.x.copy()
        accepted = self.ekf.update(inn, steering(action))
        self.features.after_update(x_before, self.ekf, accepted, action)
        self.last_action = action[0]
        self.k += 1
        self.x = self.ekf.x[0].copy()
        return self.x.copy()
