"""The trained policy as a calibrator: `kind: rl` in a scenario's calibrator list.

Each arm runs the steered EKF (cells/steered_ekf.py). Every update builds the observation
with steered_mdp.FeatureState from this iteration's batch at the prior (exactly as the training
env does), runs the actor deterministically (the Gaussian's mean, float32 numpy), and lets the
action steer the filter's update of that batch. With a policy that outputs zero the calibrator
is the default EKF (tests/policies/test_rl_calibrator.py).

Neighbour features need the cell's other arms: the episode loop calls `observe_cell` on the
first arm's calibrator with the whole cell's calibrators and batches before the updates of an
iteration (as the env does, every arm's statistics of the same iteration). Without that call,
or when the policy was trained without them, the neighbour block is zero, as for a single arm.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.elastic_states import ElasticPrior
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import (
    ACTION_DIM,
    N_NEIGHBOUR,
    WINDOW_ACTION_DIM,
    FeatureState,
    context_arrays,
    neighbour_block,
    steering,
)
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.elastic_kalman import build_filter
from fleetcal.policies.options import check_options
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
        check_options("rl", {"checkpoint": checkpoint})
        self.checkpoint = Path(checkpoint) if checkpoint else shipped_checkpoint()
        self.policy, self.metadata = cached_actor(self.checkpoint)

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        x = super().reset(problem)
        # Checkpoints from before the elastic filter carry no "estimator": they steer the EKF.
        estimator = self.metadata.get("estimator", "ekf")
        if estimator not in ESTIMATORS:
            raise ValueError(
                f"{self.checkpoint}: estimator {estimator!r} is not one this fleetcal can steer "
                f"({', '.join(ESTIMATORS)})"
            )
        tuning, elastic = ESTIMATORS[estimator]
        self.ekf = build_filter(problem, tuning, ElasticPrior() if elastic else None)
        self.features = FeatureState(1)
        self.hidden = self.policy.initial_state(1) if self.policy.recurrent else None
        self.last_action = np.zeros(WINDOW_ACTION_DIM if tuning.window else ACTION_DIM)
        self.k = 0
        return x

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the policy's mean) for observations (n, OBS_DIM); a recurrent
        policy carries its hidden state from update to update of the episode."""
        if self.hidden is not None:
            action, self.hidden = self.policy.step(obs, self.hidden)
            return action.astype(float)
        return self.policy(obs).astype(float)

    def _observe(self, batches: list[MeasurementBatch], ctx: IterationContext) -> None:
        q, p, w = pad_batches([batches])
        payload = None
        if self.ekf.elastic is not None:
            payload = np.array([ctx.payload_fraction]) * self.ekf.elastic.rated
        self._inn = self.ekf.innovations(q, p, w, np.array([ctx.period_s]), payload)
        self._obs = self.features.observe(self._inn, self.ekf, context_arrays([ctx]), None)
        self._for = batches

    def observe_cell(
        self,
        cell: list[Calibrator],
        batches: list[list[MeasurementBatch]],
        contexts: list[IterationContext],
    ) -> None:
        """Observe every RL arm of the cell on this iteration's batches and fill in the
        neighbour block (see module docstring); each arm's next `update` uses it."""
        rl = [(a, c) for a, c in enumerate(cell) if isinstance(c, RLCalibrator)]
        for a, c in rl:
            c._observe(batches[a], contexts[a])
        if len(rl) < 2 or not self.metadata.get("neighbours", True):
            return
        nis = np.array([c.features.nis_feature[0] for _, c in rl])
        jump = np.array([c.features.jump[0] for _, c in rl])
        block = neighbour_block(nis, jump)
        for i, (_, c) in enumerate(rl):
            c._obs[0, -N_NEIGHBOUR:] = block[i]

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        ctx = context if context is not None else IterationContext(iteration=self.k, horizon=0)
        if getattr(self, "_for", None) is not batches:
            self._observe(batches, ctx)
        inn, obs = self._inn, self._obs
        self._for = None
        action = self.act(obs)
        x_before = self.ekf.x.copy()
        accepted = self.ekf.update(inn, steering(action))
        self.features.after_update(x_before, self.ekf, accepted, action)
        self.last_action = action[0]
        self.k += 1
        self.x = self.ekf.geometric_x[0].copy()
        return self.x.copy()

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        return self.ekf.predict(np.asarray(q, float)[None], np.array([payload_kg]))[0]
