"""Single-arm calibration tasks in dm_control suite style: ``load(robot, task)`` returns a
``dm_env.Environment`` over the same simulation as work_cell_v0.

    from fleetcal.cells import suite
    env = suite.load("ur5", "workspace_grid")
    ts = env.reset()                       # dm_env.TimeStep, observation is a dict
    ts = env.step(np.zeros(39, np.float32))
    pixels = env.physics.render(480, 640, camera_id="overview")   # dm_control Physics

Tasks are the paper's four environments, one scenario file each (``scenarios/<task>_<robot>.yaml``):
static_point, workspace_grid, dynamic_trajectory, burst_interference; robots ur5 and irb120.
Observations are named like a suite task's (``gn_step``, ``deviation``, ``mask``, ``globals``:
the blocks of calibration_mdp's layout, bounded); the action is the 39 parameter corrections in
[-1, 1] (a fraction of each slot's trust region); the episode ends by time limit (the
scenario's iterations, or ``time_limit``), a truncation with discount 1, never a failure.
``physics`` is the picture scene (render_scene.py), posed as the cell stands.
"""

from __future__ import annotations

import collections
from pathlib import Path
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from fleetcal.cells.calibration_mdp import N_GLOBAL, P_MAX, observation_bounds
from fleetcal.cells.scenario_catalog import scenarios_dir
from fleetcal.cells.work_cell_v0 import WorkCellEnv

ROBOTS = ("ur5", "irb120")
TASKS = ("static_point", "workspace_grid", "dynamic_trajectory", "burst_interference")
ALL_TASKS = tuple((r, t) for r in ROBOTS for t in TASKS)
_BLOCKS = (("gn_step", P_MAX), ("deviation", P_MAX), ("mask", P_MAX), ("globals", N_GLOBAL))


def scenario_path(robot: str, task: str) -> Path:
    if (robot, task) not in ALL_TASKS:
        raise ValueError(f"unknown task ({robot!r}, {task!r}); known: {list(ALL_TASKS)}")
    return scenarios_dir() / f"{task}_{robot}.yaml"


def load(
    robot: str,
    task: str,
    task_kwargs: dict[str, Any] | None = None,
    environment_kwargs: dict[str, Any] | None = None,
) -> CalibrationTask:
    """The (robot, task) environment. task_kwargs: ``episode`` (the first reset's episode;
    ``random``, dm_control's seed argument, means the same); environment_kwargs:
    ``time_limit`` (iterations, at most the scenario's). Other keys are refused by name."""
    tk, ek = dict(task_kwargs or {}), dict(environment_kwargs or {})
    if "random" in tk:
        if "episode" in tk:
            raise ValueError("task_kwargs: give 'episode' or 'random', not both")
        seed = tk.pop("random")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"task_kwargs['random']: a seed, an integer >= 0, got {seed!r}")
        tk["episode"] = seed
    for kwargs, name, known in (
        (tk, "task_kwargs", {"episode"}),
        (ek, "environment_kwargs", {"time_limit"}),
    ):
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"{name}: unknown key(s) {unknown}; valid: {sorted(known)}")
    return CalibrationTask(scenario_path(robot, task), time_limit=ek.pop("time_limit", None), **tk)


class CalibrationTask(dm_env.Environment):
    """One arm calibrating itself; the dm_env face of work_cell_v0's only agent."""

    def __init__(self, scenario: Path, time_limit: int | None = None, episode: int = 0) -> None:
        self._env = WorkCellEnv(scenario, episode=episode, max_cycles=time_limit)
        if len(self._env.possible_agents) != 1:
            raise ValueError(f"{scenario}: a suite task has one robot")
        self._agent = self._env.possible_agents[0]
        self._next_episode: int | None = episode
        self._reset_next_step = True
        self._renderer: Any = None
        low, high = observation_bounds()
        self._obs_spec = collections.OrderedDict()
        start = 0
        for name, n in _BLOCKS:
            self._obs_spec[name] = specs.BoundedArray(
                (n,), np.float32, low[start : start + n], high[start : start + n], name
            )
            start += n

    def _observation(self, flat: np.ndarray) -> collections.OrderedDict:
        out, start = collections.OrderedDict(), 0
        for name, n in _BLOCKS:
            out[name] = np.asarray(flat[start : start + n], np.float32)
            start += n
        return out

    def reset(self) -> dm_env.TimeStep:
        obs, _ = self._env.reset(seed=self._next_episode)
        self._next_episode = None  # later resets: the next episode
        self._reset_next_step = False
        return dm_env.restart(self._observation(obs[self._agent]))

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        if self._reset_next_step:
            return self.reset()
        a = self._agent
        obs, rew, term, trunc, _ = self._env.step({a: np.asarray(action, np.float32)})
        o = self._observation(obs[a])
        if term[a]:
            self._reset_next_step = True
            return dm_env.termination(rew[a], o)
        if trunc[a]:
            self._reset_next_step = True
            return dm_env.truncation(rew[a], o)
        return dm_env.transition(rew[a], o)

    def observation_spec(self) -> collections.OrderedDict:
        return self._obs_spec

    def action_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((P_MAX,), np.float32, -1.0, 1.0, "parameter_correction")

    @property
    def physics(self) -> Any:
        """The picture scene's dm_control Physics, posed as the cell stands."""
        from fleetcal.cells.render_scene import renderer_for, stage_cell

        if self._renderer is None:
            self._renderer = renderer_for(self._env.cell.loaded)
        stage_cell(self._renderer, self._env.cell)
        return self._renderer.physics

    def close(self) -> None:
        self._renderer = None
