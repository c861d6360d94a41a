"""The trained RL policy as a calibrator: `kind: rl` in a scenario's calibrator list.

Each update builds the arm's observation with `calibration_mdp.agent_observation` from the
delivered batches, the current estimate, the residual EWMA and the cell's IterationContext,
exactly as the training env does, runs the actor deterministically (the Gaussian's mean) and
applies the action with `calibration_mdp.apply_action` (trust region included). The actor runs
as float32 numpy (policy_checkpoint.NumpyActor), equal to the torch actor to float precision.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.cells.calibration_mdp import (
    AgentModel,
    IterationContext,
    agent_observation,
    apply_action,
)
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.policies.base import CalibrationProblem, Calibrator, concat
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
        self.model: AgentModel = problem.agent_model()
        self.mask = self.model.mask
        self.ewma = float("nan")
        self.k = 0
        self.last_action = np.zeros(len(self.mask))
        return super().reset(problem)

    def _default_context(self) -> IterationContext:
        """Without a cell context: iteration count and the training horizon, nothing else."""
        horizon = int(self.metadata.get("horizon", 40))
        return IterationContext(iteration=self.k, horizon=max(horizon, self.k + 1))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the policy's mean) for one observation."""
        return self.policy(obs).astype(float)

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        ctx = context if context is not None else self._default_context()
        q, points = concat(batches)
        obs, _, self.ewma = agent_observation(self.model, self.x, q, points, self.ewma, ctx)
        self.last_action = self.act(obs)
        self.x, _ = apply_action(self.x, self.last_action, self.mask, self.model.trust)
        self.k += 1
        return self.x.copy()
