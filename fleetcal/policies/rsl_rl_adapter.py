"""rsl-rl batch adapter: the arms of K steered-EKF cells (cells/steered_cell.py) as the rows of
one `rsl_rl.env.VecEnv`.

Every arm is a row and all rows share one policy (parameter sharing: one policy serves every
6-axis arm). Cell slot c has a fixed arm count (`arms_per_cell`), so the row count is fixed;
every reset draws a new world from the world callable (random training regimes, or one
scenario).

Observation groups (a TensorDict with batch size [R]):
  policy   the arm's own observation (steered_mdp.OBS_DIM), what the deployed actor sees
  critic   policy + privileged truth (CriticLayout): the arm's true error and, for the
           centralised (MAPPO-style) critic, its whole cell's

Cells end by time-out only (their scenario's iteration count) and are reset at once; the
observation returned for their rows is the first one of the new episode and
`extras["time_outs"]` marks them so PPO bootstraps. The env steps all K simulations one after
another (each a few hundred microseconds) but updates every row's filter in one batched call.
TensorBoard tags (`extras["log"]`) are `calibration/...`, with no leading slash.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from fleetcal.cells.calibration_mdp import RewardConfig
from fleetcal.cells.steered_cell import SteeredCells, World
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM, WINDOW_ACTION_DIM

SUB_MM = 1.0


class CalibrationVecEnv(VecEnv):
    """Rows of SteeredCells as an rsl-rl VecEnv (see module docstring)."""

    def __init__(
        self,
        world: World,
        arms_per_cell: Sequence[int],
        episode_offset: int = 1_000_000,
        neighbours: bool = True,
        cell_critic: bool = True,
        reward: RewardConfig | None = None,
        max_episode_length: int = 80,
        device: str = "cpu",
        estimator: str = "ekf",
    ) -> None:
        if estimator not in ESTIMATORS:
            raise ValueError(f"estimator {estimator!r}: expected one of {tuple(ESTIMATORS)}")
        tuning, elastic = ESTIMATORS[estimator]
        self.cells = SteeredCells(
            world,
            arms_per_cell,
            episode_offset,
            neighbours,
            cell_critic,
            reward,
            tuning=tuning,
            elastic=elastic,
        )
        self.device = device
        self.num_envs = self.cells.R
        self.num_actions = WINDOW_ACTION_DIM if tuning.window > 0 else ACTION_DIM
        self.max_episode_length = int(max_episode_length)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self.cfg: dict[str, Any] = {
            "arms_per_cell": list(arms_per_cell),
            "episode_offset": int(episode_offset),
            "obs_dim": OBS_DIM,
            "action_dim": self.num_actions,
            "neighbours": neighbours,
            "cell_critic": cell_critic,
            "estimator": estimator,
        }
        self._return = np.zeros(self.num_envs)
        self._finished: list[dict[str, float]] = []
        self.agent_steps = 0

    def _obs_td(self) -> TensorDict:
        policy = torch.from_numpy(self.cells.obs.copy()).to(self.device)
        priv = torch.from_numpy(self.cells.privileged()).to(self.device)
        critic = torch.cat([policy, priv], dim=1)
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self._obs_td()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        act = actions.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, -1)
        _obs, rew, done, finished = self.cells.step(act)
        self.agent_steps += self.num_envs
        self._return += rew
        self.episode_length_buf += 1
        for f in finished:
            rows = f["rows"]
            for i, r in enumerate(rows):
                self._finished.append(
                    {
                        "cell": float(f["cell"]),
                        "arms": float(len(rows)),
                        "episode": float(f["episode"]),
                        "e_initial_mm": float(f["e_initial_mm"][i]),
                        "e_final_mm": float(f["e_final_mm"][i]),
                        "return": float(self._return[r]),
                    }
                )
            self._return[rows] = 0.0
            self.episode_length_buf[torch.as_tensor(rows)] = 0
        dones = torch.from_numpy(done).to(self.device, torch.long)
        e_now = self.cells.last_e_new
        log = {
            "calibration/e_rms_mm": float(np.mean(e_now)),
            "calibration/sub_mm_fraction": float(np.mean(e_now < SUB_MM)),
            "calibration/failed_resets": float(self.cells.failed_resets),
        }
        if finished:
            recent = self._finished[-sum(len(f["rows"]) for f in finished) :]
            log["calibration/final_e_rms_mm"] = float(np.mean([f["e_final_mm"] for f in recent]))
            log["calibration/episode_return"] = float(np.mean([f["return"] for f in recent]))
        extras = {"time_outs": torch.from_numpy(done).to(self.device), "log": log}
        return self._obs_td(), torch.from_numpy(rew.astype(np.float32)), dones, extras

    def pop_finished(self) -> list[dict[str, float]]:
        """Per-arm summaries of the episodes finished since the last call."""
        out, self._finished = self._finished, []
        return out
