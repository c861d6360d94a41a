"""rsl-rl batch adapter: K calibration cells x N arms as the rows of one `rsl_rl.env.VecEnv`.

Every arm is a row and all rows share one policy (parameter sharing, as DESIGN.md's "one policy
serves every robot type" asks). Row r belongs to cell r // N, arm r % N.

Observation groups (a TensorDict with batch size [K * N]):
  policy   the arm's own MDP observation (OBS_DIM), what the deployed actor sees
  critic   policy + the arm's privileged truth (PRIV_DIM), for the centralised critic only

Episodes: a cell's arms start and end together. A cell is done when any of its arms terminates
or truncates, or when the rsl-rl episode counter `episode_length_buf` reaches
`max_episode_length`; it is then reset at once with a fresh world (automatic reset), and the
observation returned for its rows is the first one of the new episode. `extras["time_outs"]`
marks rows that ended by the time limit and were not terminated, so PPO bootstraps them.

rsl-rl may overwrite `episode_length_buf` (OnPolicyRunner.learn(init_at_random_ep_len=True)
randomises it to desynchronise resets). Rows of a cell share one counter: before every step the
cell's counter is the largest of its rows', and the cell times out when it reaches the limit.

Each reset draws a new episode seed, `episode_offset + counter * K + cell`, so no two episodes of
a training run share a world and training worlds never coincide with evaluation episodes
(which count from 0) as long as the offset is large.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import OBS_DIM, P_MAX
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.poses import UnreachableRegionError
from fleetcal.cells.scenario_loader import LoadedScenario

SUB_MM = 1.0
MAX_RESET_TRIES = 20


class CalibrationVecEnv(VecEnv):
    """K cells x N arms as rows of an rsl-rl VecEnv (see module docstring)."""

    def __init__(
        self,
        loaded: LoadedScenario,
        num_cells: int,
        episode_offset: int = 1_000_000,
        device: str = "cpu",
    ) -> None:
        if num_cells < 1:
            raise ValueError(f"num_cells must be >= 1, got {num_cells}")
        self.loaded = loaded
        self.num_cells = num_cells
        self.episode_offset = int(episode_offset)
        self.device = device
        self.failed_resets = 0
        self.cells = [
            CalibrationCell(loaded, episode=self.episode_offset + c) for c in range(num_cells)
        ]
        self.n_arms = self.cells[0].n_agents
        self.num_envs = num_cells * self.n_arms
        self.num_actions = P_MAX
        self.max_episode_length = int(self.cells[0].horizon)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self.cfg: dict[str, Any] = {
            "scenario": loaded.scenario.name,
            "num_cells": num_cells,
            "arms_per_cell": self.n_arms,
            "robot_ids": loaded.robot_ids,
            "episode_offset": self.episode_offset,
            "obs_dim": OBS_DIM,
            "p_max": P_MAX,
        }
        self.episodes_started = np.zeros(num_cells, dtype=np.int64)
        self.episode_ids = np.zeros(num_cells, dtype=np.int64)
        self._obs = np.zeros((self.num_envs, OBS_DIM), np.float32)
        priv = [self._reset_cell(c) for c in range(num_cells)]
        self.priv_dim = priv[0].shape[1]
        self._priv = np.zeros((self.num_envs, self.priv_dim), np.float32)
        for c, p in enumerate(priv):
            self._priv[self._rows(c)] = p
        self._e0 = np.array([cell.e_rms_mm for cell in self.cells], float).reshape(-1)
        self._finished: list[dict[str, float]] = []
        self._return = np.zeros(self.num_envs)

    # -- helpers -----------------------------------------------------------------------------
    def _rows(self, c: int) -> slice:
        return slice(c * self.n_arms, (c + 1) * self.n_arms)

    def next_episode(self, c: int) -> int:
        """The episode number of cell c's next reset (cell index x episode counter)."""
        return self.episode_offset + int(self.episodes_started[c]) * self.num_cells + c

    def _reset_cell(self, c: int) -> np.ndarray:
        """Reset cell c on a fresh world; returns its privileged block. A world whose pose
        program cannot be built (unreachable targets) is skipped for the next seed."""
        for _ in range(MAX_RESET_TRIES):
            ep = self.next_episode(c)
            self.episodes_started[c] += 1
            try:
                obs = self.cells[c].reset(episode=ep)
            except (UnreachableRegionError, ConfigError):
                self.failed_resets += 1
                continue
            self.episode_ids[c] = ep
            self._obs[self._rows(c)] = np.asarray(obs, np.float32)
            return np.asarray(self.cells[c].privileged(), np.float32)
        raise RuntimeError(f"cell {c}: {MAX_RESET_TRIES} consecutive worlds failed to build")

    def _obs_td(self) -> TensorDict:
        policy = torch.from_numpy(self._obs.copy()).to(self.device)
        critic = torch.cat([policy, torch.from_numpy(self._priv.copy()).to(self.device)], dim=1)
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs])

    def _sync_episode_lengths(self) -> None:
        """Rows of one cell share a counter: take the largest (rsl-rl may have randomised it)."""
        buf = self.episode_length_buf.view(self.num_cells, self.n_arms)
        cell_len = buf.max(dim=1, keepdim=True).values.clamp(0, self.max_episode_length - 1)
        self.episode_length_buf[:] = cell_len.expand(-1, self.n_arms).reshape(-1)

    # -- VecEnv ------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        return self._obs_td()

    def reset(self) -> tuple[TensorDict, dict]:
        """Reset every cell on fresh worlds (rsl-rl itself never calls this)."""
        for c in range(self.num_cells):
            self._priv[self._rows(c)] = self._reset_cell(c)
        self.episode_length_buf.zero_()
        self._e0 = np.array([cell.e_rms_mm for cell in self.cells], float).reshape(-1)
        self._return[:] = 0.0
        return self._obs_td(), {}

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        act = actions.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, P_MAX)
        self._sync_episode_lengths()
        self.episode_length_buf += 1
        limit = (self.episode_length_buf >= self.max_episode_length).cpu().numpy()
        rewards = np.zeros(self.num_envs, np.float32)
        terminated = np.zeros(self.num_envs, bool)
        truncated = np.zeros(self.num_envs, bool)
        e_now = np.zeros(self.num_envs)
        finished: list[dict[str, float]] = []
        for c, cell in enumerate(self.cells):
            rows = self._rows(c)
            obs, rew, term, trunc, _ = cell.step(act[rows])
            rewards[rows] = rew
            self._return[rows] += rew
            e_now[rows] = cell.e_rms_mm
            term = np.asarray(term, bool)
            trunc = np.asarray(trunc, bool) | limit[rows]
            if term.any() or trunc.any():
                terminated[rows] = term
                truncated[rows] = ~term  # arms ended with their cell: a time limit for them
                for a in range(self.n_arms):
                    finished.append(self._episode_summary(c, a, float(e_now[rows][a])))
                self._priv[rows] = self._reset_cell(c)
                self.episode_length_buf[rows] = 0
                self._e0[rows] = cell.e_rms_mm
                self._return[rows] = 0.0
            else:
                self._obs[rows] = np.asarray(obs, np.float32)
                self._priv[rows] = np.asarray(cell.privileged(), np.float32)
        dones = torch.from_numpy(terminated | truncated).to(self.device, torch.long)
        extras = {
            "time_outs": torch.from_numpy(truncated & ~terminated).to(self.device),
            "log": self._log(e_now, finished),
        }
        return self._obs_td(), torch.from_numpy(rewards).to(self.device), dones, extras

    # -- logging -----------------------------------------------------------------------------
    def _episode_summary(self, c: int, a: int, e_final: float) -> dict[str, float]:
        cell = self.cells[c]
        return {
            "cell": float(c),
            "arm": float(a),
            "episode": float(self.episode_ids[c]),
            "e_initial_mm": float(self._e0[c * self.n_arms + a]),
            "e_final_mm": e_final,
            "iterations": float(cell.iteration),
            "return": float(self._return[c * self.n_arms + a]),
        }

    def _log(self, e_now: np.ndarray, finished: list[dict[str, float]]) -> dict[str, float]:
        """Scalars for rsl-rl's logger; keys start with '/' to pick their own namespace."""
        log = {
            "/calibration/e_rms_mm": float(np.mean(e_now)),
            "/calibration/sub_mm_fraction": float(np.mean(e_now < SUB_MM)),
            "/calibration/failed_resets": float(self.failed_resets),
        }
        if finished:
            self._finished.extend(finished)
            fin = np.array([f["e_final_mm"] for f in finished])
            ini = np.array([f["e_initial_mm"] for f in finished])
            log["/calibration/final_e_rms_mm"] = float(np.mean(fin))
            log["/calibration/final_over_initial"] = float(np.mean(fin / np.maximum(ini, 1e-6)))
            log["/calibration/episode_return"] = float(np.mean([f["return"] for f in finished]))
        return log

    def pop_finished(self) -> list[dict[str, float]]:
        """Summaries of the episodes finished since the last call (for training progress)."""
        out, self._finished = self._finished, []
        return out
