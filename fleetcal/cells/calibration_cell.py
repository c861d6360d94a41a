"""A work cell as a multi-agent calibration problem, free of any RL framework.

The PettingZoo env (work_cell_v0) and the rsl-rl batch adapter both wrap this class. One
agent per arm; the MDP is calibration_mdp's. The timeline is `fleetcal run`'s
(fleet/episode.py), so a calibrator driven through the cell sees the same world:

    reset():   sim iteration 0 -> batches_0, validation truth_0; E_0 = E(x_0, truth_0)
               obs_0 from batches_0 at x_0
    step(a_k): x_{k+1} = x_k + trust * clip(a_k)      (excess beyond |a| = 1 penalised)
               E_{k+1} = E(x_{k+1}, truth_k)          (= run_episode's trace[k + 1])
               reward_k from E(x_k, truth_k) -> E_{k+1} (drift of the truth is not the agent's)
               then, unless truncated, sim iteration k+1 -> obs_{k+1} at x_{k+1}

Collisions never execute (CellSimulation drops the pose), occluded poses yield nothing;
infos count both. Truncation at the scenario's iteration count; no termination.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.agent_pass import agent_step
from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import (
    DEV_CLIP,
    OBS_DIM,
    P_MAX,
    RESIDUAL_FLOOR_MM,
    AgentModel,
    IterationContext,
    RewardConfig,
)
from fleetcal.cells.cell_batch_mdp import (
    StackedModels,
    e_rms_mm,
    observations,
    padded_readings,
)
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome, WorkspaceChecker
from fleetcal.cells.collision_world import workspace_for
from fleetcal.cells.identifiability import identifiable_subsets
from fleetcal.cells.iteration_context import ContextColumns, context_columns
from fleetcal.cells.mdp_kernels import all_finite
from fleetcal.cells.params import ANGULAR
from fleetcal.cells.scenario_loader import LoadedScenario

PRIV_DIM = P_MAX + 1  # true parameter error per slot (/ prior sigma, masked), log10 true E_rms
DEG = np.pi / 180.0
# Same defaults as policies.base.CalibrationProblem (cells may not import policies; the
# agreement test checks they stay equal).
TRUST_LENGTH_MM, TRUST_ANGLE_DEG = 2.0, 0.25
PRIOR_LENGTH_MM, PRIOR_ANGLE_DEG, PRIOR_BASE_MM, PRIOR_BASE_DEG = 2.0, 0.2, 10.0, 1.0


def state_dim(n_agents: int) -> int:
    """Length of CalibrationCell.state() for a cell of n_agents arms."""
    return n_agents * (OBS_DIM + PRIV_DIM)


def agent_models_for(sim: CellSimulation) -> list[AgentModel]:
    """What each arm's agent legitimately knows: nominal model, identifiable subset of its
    pose program, trust region, datasheet prior and measurement sigma."""
    subsets = identifiable_subsets(
        sim.arms, [p.identification_poses() for p in sim.programs], sim.loaded.scenario.hayati
    )
    trust = np.where(ANGULAR, TRUST_ANGLE_DEG * DEG, TRUST_LENGTH_MM * 1e-3)
    prior = np.where(ANGULAR, PRIOR_ANGLE_DEG * DEG, PRIOR_LENGTH_MM * 1e-3)
    prior[30:33], prior[33:36] = PRIOR_BASE_MM * 1e-3, PRIOR_BASE_DEG * DEG
    spec = sim.tracker.spec
    models = []
    for geom, idx, robot in zip(sim.arms, subsets, sim.loaded.robots, strict=True):
        sigma = float(np.hypot(spec.transverse_um * 1e-6, robot.repeatability / 3.6))
        models.append(AgentModel(geom, idx, trust.copy(), prior.copy(), sigma))
    return models


class CalibrationCell:
    """One cell, A agents. Arrays are indexed by agent in scenario order (`agent_ids`)."""

    def __init__(
        self,
        loaded: LoadedScenario,
        episode: int = 0,
        workspace: WorkspaceChecker | str | None = "auto",
    ) -> None:
        """workspace: "auto" (the cell's FCL world), None (no checks) or a checker."""
        self.loaded = loaded
        sc = loaded.scenario
        self.agent_ids: list[str] = loaded.robot_ids
        self.n_agents = len(self.agent_ids)
        self.horizon: int = sc.iterations
        self.reward_config = RewardConfig(**sc.reward.model_dump())
        self.workspace = workspace_for(loaded) if workspace == "auto" else workspace
        self.stack = ArmStack(list(loaded.arms))
        self.episode = int(episode)
        self._next_episode = self.episode
        self.sim: CellSimulation | None = None
        self.iteration = 0
        self.e_rms_mm = np.full(self.n_agents, np.nan)

    # ---- episode ------------------------------------------------------------------------

    def reset(self, episode: int | None = None) -> np.ndarray:
        """Start an episode (default: the next one; the constructor's on the first reset)
        and return obs (A, OBS_DIM) float32 of iteration 0."""
        self.episode = self._next_episode if episode is None else int(episode)
        self._next_episode = self.episode + 1
        if self.sim is not None:
            self.sim.twin.release()  # the episode is over: its MuJoCo model serves the next
        self.sim, self.models = self._world(self.episode)
        A = self.n_agents
        self.stacked = StackedModels.of(self.models)
        self.validation_q = np.stack(self.sim.validation_q)
        self.x = np.zeros((A, P_MAX))
        self.ewma_mm = np.full(A, np.nan)
        self.iteration = 0
        self._advance()
        self.obs, pred = self._observe(self.columns)
        self.e_prev_mm = e_rms_mm(pred, self.outcome.validation_truth)
        self.e_initial_mm = self.e_prev_mm.copy()
        self.e_rms_mm = self.e_prev_mm.copy()
        self._trace = [self.e_rms_mm.copy()]
        return self.obs

    def _world(self, episode: int) -> tuple[CellSimulation, list[AgentModel]]:
        """A fresh simulation of `episode` and its agents' models. Building one is cheap
        (compiled pose kernels, the twin compiled once per layout), so a repeated episode is
        simply rebuilt from its seed."""
        sim = CellSimulation(self.loaded, episode, self.workspace)
        return sim, agent_models_for(sim)

    def _advance(self) -> None:
        """One simulation iteration: new batches and new truth."""
        self.outcome: IterationOutcome = self.sim.step()
        self.columns: ContextColumns = context_columns(self.sim, self.outcome)

    @property
    def contexts(self) -> list[IterationContext]:
        """Every agent's IterationContext of the current iteration."""
        return self.columns.contexts()

    def _observe(self, contexts: ContextColumns) -> tuple[np.ndarray, np.ndarray]:
        """Observations of the current batches at the current estimate, and the estimate's
        validation predictions (one FK pass serves both)."""
        obs, self.residual_mm, self.ewma_mm, pred = observations(
            self.stack,
            self.stacked,
            self.x,
            self.outcome.batches,
            self.ewma_mm,
            contexts,
            self.validation_q,
            padded_readings(self.outcome),
        )
        return obs, pred

    @property
    def done(self) -> bool:
        return self.iteration >= self.horizon

    @property
    def trace_mm(self) -> np.ndarray:
        """(A, k + 1): E_rms before any update, then after each update so far."""
        return np.stack(self._trace, axis=1)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """actions (A, P_MAX) in [-1, 1] -> obs, rewards (A,), terminated, truncated (A,),
        infos (one dict per agent describing the iteration this step closed)."""
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        if self.done:
            raise RuntimeError("episode is over (truncated); call reset()")
        actions = np.asarray(actions, float).reshape(self.n_agents, P_MAX)
        # NaN would poison the estimate for the episode
        if not all_finite(actions):
            bad = [self.agent_ids[i] for i in np.flatnonzero(~np.isfinite(actions).all(axis=1))]
            raise ValueError(f"actions are not finite (NaN or inf) for agent(s) {bad}")
        k, out, ctx_k = self.iteration, self.outcome, self.columns
        last = k + 1 >= self.horizon
        if last:
            # No further sim iteration: the last batches seen from the final estimate.
            contexts = ctx_k.at_iteration(self.horizon)
        else:
            # The world does not depend on the estimate: it steps first, so a step that
            # raises there leaves the estimate and the iteration as they were (the world's
            # streams have moved on: reset() after such an error).
            self._advance()
            contexts = self.columns
        self.iteration = k + 1
        # The next action starts from this estimate against the new truth (the last step's
        # own truth when there is none).
        next_truth = out.validation_truth if last else self.outcome.validation_truth
        # The actions into the estimate, its observations and the scores (agent_pass).
        self.x, excess, self.obs, self.ewma_mm, self.residual_mm, e_new, e_next, r = agent_step(
            self.stack, self.stacked, self.x, actions, padded_readings(self.outcome),
            self.validation_q, self.ewma_mm, contexts, self.reward_config,
            out.validation_truth, next_truth, self.e_prev_mm, self.e_initial_mm,
            out.skipped_collision, max(self.sim.n_meas, 1), k, self.horizon,
        )  # fmt: skip
        if out.fresh is not None:  # the step's own counts: one batch per arm, nothing held
            delivered = out.fresh[3].tolist()
        else:
            delivered = [sum(len(b) for b in bs) for bs in out.batches]
        cols = zip(
            e_new.tolist(),
            np.asarray(self.e_prev_mm, float).tolist(),
            np.asarray(excess, float).tolist(),
            np.asarray(out.skipped_collision).tolist(),
            np.asarray(out.lost_occlusion).tolist(),
            np.asarray(out.lost_tracker).tolist(),
            delivered,
            ctx_k.clearance_m.tolist(),
            strict=True,
        )
        keys = (
            "iteration",
            "e_rms_mm",
            "e_before_mm",
            "trust_excess",
            "skipped_collision",
            "lost_occlusion",
            "lost_tracker",
            "delivered",
            "clearance_m",
        )
        infos = [dict(zip(keys, (k, *row), strict=True)) for row in cols]
        self.e_rms_mm = e_new
        self._trace.append(e_new.copy())
        self.e_prev_mm = e_next
        truncated = (np.ones if self.done else np.zeros)(self.n_agents, dtype=bool)
        return self.obs, r, np.zeros(self.n_agents, dtype=bool), truncated, infos

    # ---- centralised critic -------------------------------------------------------------

    def privileged(self) -> np.ndarray:
        """(A, PRIV_DIM) float32: remaining true parameter error (x_true - x) / prior sigma on
        the identifiable slots (clipped like the deviation), then log10 of the true E_rms [mm]
        of the current estimate. The parameter error lives in a redundant parameterisation
        (j1_dd vs base_dz...), so it need not reach zero; E_rms does."""
        if self.sim is None:
            raise RuntimeError("call reset() first")
        x_true = self.sim.true_parameters()
        m = self.stacked
        err = np.clip(np.where(m.mask, (x_true - self.x) / m.prior_sigma, 0.0), -DEV_CLIP, DEV_CLIP)
        e = np.log10(np.maximum(self.e_prev_mm, RESIDUAL_FLOOR_MM))
        return np.concatenate([err, e[:, None]], axis=1).astype(np.float32)

    def state(self) -> np.ndarray:
        """Global critic state (state_dim(A),) float32: every agent's observation, then every
        agent's privileged features, agent-major."""
        priv = self.privileged()
        return np.concatenate([self.obs.reshape(-1), priv.reshape(-1)])

    @property
    def state_dim(self) -> int:
        return state_dim(self.n_agents)


__all__ = ["PRIV_DIM", "CalibrationCell", "agent_models_for", "state_dim"]
