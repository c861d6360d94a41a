"""A gymnasium view of a one-arm cell: the same simulation as work_cell_v0, for single-agent
tooling (gymnasium's vector envs, wrappers, Stable-Baselines-style learners).

Registered as ``fleetcal/SingleArmCalibration-v0``; ``gymnasium.make(ID, scenario=...)`` or
``SingleArmEnv()`` for the quickstart (one UR5). Observation, action, reward and truncation are
work_cell_v0's for its only agent; ``info`` is that agent's step info.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np

from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.work_cell_v0 import WorkCellEnv

ENV_ID = "fleetcal/SingleArmCalibration-v0"


class SingleArmEnv(gymnasium.Env):
    """One arm of a calibrating cell as a gymnasium Env (a cell with one robot only)."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scenario: str | Path | LoadedScenario | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        self.cell_env = WorkCellEnv(scenario, render_mode=render_mode, **kwargs)
        if len(self.cell_env.possible_agents) != 1:
            n = len(self.cell_env.possible_agents)
            raise ValueError(f"SingleArmEnv needs a one-robot scenario, this one has {n} robots")
        self.agent = self.cell_env.possible_agents[0]
        self.observation_space = self.cell_env.observation_space(self.agent)
        self.action_space = self.cell_env.action_space(self.agent)
        self.render_mode = render_mode

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """seed = the scenario's episode number, as in work_cell_v0."""
        super().reset(seed=seed)
        obs, infos = self.cell_env.reset(seed=seed, options=options)
        return obs[self.agent], infos[self.agent]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = self.agent
        obs, rew, term, trunc, infos = self.cell_env.step({a: action})
        return obs[a], rew[a], term[a], trunc[a], infos[a]

    def render(self) -> np.ndarray | None:
        return self.cell_env.render()

    def close(self) -> None:
        self.cell_env.close()


if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point=f"{__name__}:SingleArmEnv")
