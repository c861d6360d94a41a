"""K work cells whose arms run steered EKFs: the training world of the learned calibrator.

Cell slot c has a fixed arm count (so the row count is fixed for the learner); every reset
draws a new world from `world(c, episode)` (a LoadedScenario: the training regime sampler, or
one fixed scenario). All rows' filters live in one SteeredEKF, so an env step is K simulation
steps, then one batched filter update and one batched innovation pass across every arm of
every cell (one compiled Jacobian call), whatever K is.

Timeline of one cell (fleetcal run's, fleet/episode.py): reset draws sim iteration 0 (batches,
truth_0) and computes the innovations and observation at x_0 = 0; step(a_k) steers the update
on batches_k, E_k+1 = E(x_k+1, truth_k), reward from E(x_k, truth_k) -> E_k+1, then sim
iteration k+1 and the next observation. A cell ends (time-out, never a termination) after its
scenario's iteration count and is reset on a fresh world at once.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_cell import agent_models_for
from fleetcal.cells.calibration_mdp import RESIDUAL_FLOOR_MM, RewardConfig
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.cells.collision_world import workspace_for
from fleetcal.cells.elastic_states import ElasticModel
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.poses import UnreachableRegionError
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.steered_ekf import ELASTIC_TUNING, EkfTuning, SteeredEKF, Steering
from fleetcal.cells.steered_mdp import (
    P_MAX,
    CriticLayout,
    FeatureState,
    context_arrays,
    rewards,
    steering,
)

World = Callable[[int, int], LoadedScenario]
MAX_RESET_TRIES = 20
FAULT_SCALE_RAD = np.deg2rad(0.1)


@dataclass
class _Slot:
    sim: CellSimulation
    loaded: LoadedScenario
    episode: int
    horizon: int
    iteration: int
    outcome: IterationOutcome
    contexts: list
    val_q: np.ndarray  # (n, V, 6)


class SteeredCells:
    """K cells, R rows (arms) in cell order; see module docstring."""

    def __init__(
        self,
        world: World,
        arms_per_cell: Sequence[int],
        episode_offset: int = 1_000_000,
        neighbours: bool = True,
        cell_critic: bool = True,
        reward: RewardConfig | None = None,
        tuning: EkfTuning | None = None,
        collisions: bool = True,
        elastic: bool = False,
    ) -> None:
        self.world, self.counts = world, [int(n) for n in arms_per_cell]
        self.episode_offset = int(episode_offset)
        self.neighbours, self.cell_critic = neighbours, cell_critic
        self.reward_cfg, self.collisions = reward, collisions
        self.elastic = bool(elastic)
        self.tuning = tuning or (ELASTIC_TUNING if self.elastic else EkfTuning())
        starts = np.cumsum([0, *self.counts])
        self.rows = [np.arange(starts[c], starts[c + 1]) for c in range(len(self.counts))]
        self.R = int(starts[-1])
        self.layout = CriticLayout()
        self.started = np.zeros(len(self.counts), np.int64)
        self.failed_resets = 0
        self.features = FeatureState(self.R)
        self.slots: list[_Slot | None] = [None] * len(self.counts)
        self.e_prev = np.zeros(self.R)
        self.e0 = np.zeros(self.R)
        self._arms: list = [None] * self.R
        self._models: list = [None] * self.R
        for c in range(len(self.counts)):
            self._reset_slot(c)
        self._rebuild_filter(range(self.R))
        self._observe()
        self._e0 = self.e_now.copy()

    # ---- worlds ---------------------------------------------------------------------------
    @property
    def num_cells(self) -> int:
        return len(self.counts)

    def _next_episode(self, c: int) -> int:
        return self.episode_offset + int(self.started[c]) * self.num_cells + c

    def _reset_slot(self, c: int) -> None:
        """A fresh world for slot c (its rows' filters are rebuilt by the caller)."""
        old = self.slots[c]
        if old is not None:
            old.sim.twin.release()  # its episode is over: the model serves a later twin
        for _ in range(MAX_RESET_TRIES):
            ep = self._next_episode(c)
            self.started[c] += 1
            loaded = self.world(c, ep)
            if len(loaded.arms) != self.counts[c]:
                raise ValueError(
                    f"world for cell {c} has {len(loaded.arms)} arms, expected {self.counts[c]}"
                )
            try:
                ws = workspace_for(loaded) if self.collisions else None
                sim = CellSimulation(loaded, ep, ws)
            except (UnreachableRegionError, ConfigError):
                self.failed_resets += 1
                continue
            break
        else:
            raise RuntimeError(f"cell {c}: {MAX_RESET_TRIES} consecutive worlds failed to build")
        rows = self.rows[c]
        for i, (r, model) in enumerate(zip(rows, agent_models_for(sim), strict=True)):
            self._arms[r] = sim.arms[i]
            self._models[r] = model
        out = sim.step()
        self.slots[c] = _Slot(
            sim,
            loaded,
            ep,
            loaded.scenario.iterations,
            0,
            out,
            contexts_for(sim, out),
            np.stack(sim.validation_q),
        )
        self.features.reset_rows(rows)

    @property
    def paired(self) -> bool:
        """Whether an unsteered twin of the filters runs beside them (a paired baseline)."""
        return bool(self.reward_cfg is not None and self.reward_cfg.paired_baseline)

    def _rebuild_filter(self, new_rows: Sequence[int] | np.ndarray) -> None:
        """Filters of every row in one SteeredEKF; rows in new_rows start from their prior
        (and the same for the unsteered baseline's, when the reward is paired)."""
        self.ekf = self._fresh_filter(new_rows, getattr(self, "ekf", None))
        if self.paired:
            self.base = self._fresh_filter(new_rows, getattr(self, "base", None))

    def _fresh_filter(
        self, new_rows: Sequence[int] | np.ndarray, old: SteeredEKF | None
    ) -> SteeredEKF:
        models = self._models
        mask = np.stack([m.mask for m in models])
        prior = np.stack([m.prior_sigma for m in models])
        trust = np.stack([m.trust for m in models])
        meas = np.array([m.meas_sigma_m for m in models])
        el = ElasticModel(self._arms) if self.elastic else None
        fresh = SteeredEKF(ArmStack(self._arms), mask, prior, trust, meas, self.tuning, el)
        if old is not None:
            fresh.adopt(old, np.setdiff1d(np.arange(self.R), np.asarray(list(new_rows), int)))
        return fresh

    # ---- observation ----------------------------------------------------------------------
    def _val_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Validation joints and truth of every row, padded to the longest set (R, V, ...)."""
        V = max(s.val_q.shape[1] for s in self.slots)
        q = np.zeros((self.R, V, 6))
        t = np.zeros((self.R, V, 3))
        self._vcount = np.zeros(self.R, int)
        for c, s in enumerate(self.slots):
            n = s.val_q.shape[1]
            q[self.rows[c], :n], q[self.rows[c], n:] = s.val_q, s.val_q[:, :1]
            t[self.rows[c], :n] = s.outcome.validation_truth
            self._vcount[self.rows[c]] = n
        return q, t

    def _e_rms(self, pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
        d2 = ((truth - pred) ** 2).sum(axis=2)
        V = d2.shape[1]
        keep = np.arange(V)[None, :] < self._vcount[:, None]
        return np.sqrt((d2 * keep).sum(axis=1) / self._vcount) * 1e3

    def _observe(self) -> None:
        batches = [
            self.slots[c].outcome.batches[i]
            for c in range(self.num_cells)
            for i in range(self.counts[c])
        ]
        q, p, w = pad_batches(batches)
        ctxs = [ctx for s in self.slots for ctx in s.contexts]
        dt = np.array([ctx.period_s for ctx in ctxs])
        payload = None
        if self.ekf.elastic is not None:
            payload = np.array([c.payload_fraction for c in ctxs]) * self.ekf.elastic.rated
        self.inn = self.ekf.innovations(q, p, w, dt, payload)
        groups = self.rows if self.neighbours else None
        self.obs = self.features.observe(self.inn, self.ekf, context_arrays(ctxs), groups)
        self.val_q, self.val_truth = self._val_truth()
        self.e_now = self._e_rms(self.ekf.predict(self.val_q), self.val_truth)
        if self.paired:
            self.base_inn = self.base.innovations(q, p, w, dt, payload)
            self.base_e_now = self._e_rms(self.base.predict(self.val_q), self.val_truth)

    # ---- step -----------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
        """actions (R, 4) -> obs (R, OBS_DIM), rewards (R,), done (R,) and one summary dict
        per finished cell (episode, rows, initial and final E_rms, return is the caller's)."""
        actions = np.asarray(actions, float).reshape(self.R, -1)
        x_before = self.ekf.x.copy()
        e_before = self.e_now.copy()
        accepted = self.ekf.update(self.inn, steering(actions))
        self.features.after_update(x_before, self.ekf, accepted, actions)
        e_new = self._e_rms(self.ekf.predict(self.val_q), self.val_truth)
        k = np.zeros(self.R, int)
        horizon = np.zeros(self.R, int)
        for c, s in enumerate(self.slots):
            k[self.rows[c]], horizon[self.rows[c]] = s.iteration, s.horizon
        cfg = self.reward_cfg or RewardConfig()
        baseline = None
        if self.paired:
            base_before = self.base_e_now.copy()
            self.base.update(self.base_inn, Steering.neutral(self.R))
            baseline = (base_before, self._e_rms(self.base.predict(self.val_q), self.val_truth))
        rew = rewards(cfg, e_before, e_new, self._e0, actions, k, horizon, baseline)
        done = np.zeros(self.R, bool)
        finished: list[dict] = []
        reset_rows: list[int] = []
        for c, s in enumerate(self.slots):
            s.iteration += 1
            rows = self.rows[c]
            if s.iteration >= s.horizon:
                done[rows] = True
                finished.append(
                    {
                        "cell": c,
                        "episode": s.episode,
                        "rows": rows,
                        "e_initial_mm": self._e0[rows].copy(),
                        "e_final_mm": e_new[rows].copy(),
                    }
                )
                self._reset_slot(c)
                reset_rows.extend(rows.tolist())
            else:
                s.outcome = s.sim.step()
                s.contexts = contexts_for(s.sim, s.outcome)
        if reset_rows:
            self._rebuild_filter(reset_rows)
        self._observe()
        if reset_rows:
            self._e0[reset_rows] = self.e_now[reset_rows]
        self.last_e_new = e_new
        return self.obs, rew, done, finished

    # ---- critic ---------------------------------------------------------------------------
    def privileged(self) -> np.ndarray:
        """(R, CriticLayout.dim) float32: per arm the true remaining slot error / prior sigma
        (masked, clipped +-5), log10 true E_rms, active fault / 0.1 deg, log10 noise factor,
        dropout; then the cell block (arms / 4, mean and max log10 E_rms over the cell, any
        fault, mean noise factor), zero when the critic is per-arm (ablation)."""
        out = np.zeros((self.R, self.layout.dim), np.float32)
        e_log = np.log10(np.maximum(self.e_now, RESIDUAL_FLOOR_MM))
        for c, s in enumerate(self.slots):
            rows = self.rows[c]
            x_true = s.sim.true_parameters()
            m = self.ekf.mask[rows]
            prior = np.stack([self._models[r].prior_sigma for r in rows])
            err = np.where(m[:, :P_MAX], (x_true - self.ekf.geometric_x[rows]) / prior, 0.0)
            cond = s.outcome.conditions
            fault = np.abs(cond.fault_rad).sum(axis=1) / FAULT_SCALE_RAD
            burst = np.log10(np.maximum(cond.noise_factor, 1.0))
            own = np.column_stack([np.clip(err, -5, 5), e_log[rows], fault, burst, cond.dropout])
            out[rows, : self.layout.own] = own
            if self.cell_critic:
                cell = (
                    len(rows) / 4.0,
                    e_log[rows].mean(),
                    e_log[rows].max(),
                    float(fault.max() > 0),
                    burst.mean(),
                )
                out[rows, self.layout.own :] = cell
        return out


__all__ = ["P_MAX", "SteeredCells", "World"]
