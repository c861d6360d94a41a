"""work_cell_v0: a robot work cell calibrating itself, as a PettingZoo parallel environment.

Env card
========

| fact              | value                                                              |
|-------------------|--------------------------------------------------------------------|
| import            | `from fleetcal.cells import work_cell_v0`                          |
| registered id     | `fleetcal/work_cell_v0`, "parallel" and "aec" registries (on import) |
| API               | Parallel (`parallel_env`); AEC via `env` (parallel_to_aec)         |
| agents            | one per arm, named by the scenario's robot ids (`r0`, `r1`, ...)   |
| action space      | Box(-1, 1, (39,), float32): parameter correction / trust region    |
| observation space | Box((124,), float32), layout below                                 |
| state space       | Box((A * (124 + 40),), float32): all observations, then privileged |
| reward            | scenario `reward.kind`: multi_objective, sparse or time_weighted   |
| truncation        | after the scenario's `iterations` steps; never terminates          |
| seeding           | `reset(seed=s)` is episode s of the scenario, the world that       |
|                   | `fleetcal run` episode s sees (SeedSequence(seed, spawn_key=(s,))) |
| determinism       | same scenario + seed + actions -> same everything                  |
| simulation        | fleetcal.cells.calibration_cell.CalibrationCell (MuJoCo twin, FCL  |
|                   | workspace, tracker, shared disturbances); this module adapts it    |

Make: `pettingzoo.make("parallel", "fleetcal/work_cell_v0", scenario="scenarios/x.yaml")`.

Observation (per agent; slot k = parameter k of fleetcal.cells.params, identical for every
6-axis arm so one policy serves all):

| index      | content                                                                      |
|------------|------------------------------------------------------------------------------|
| 0 - 38     | damped Gauss-Newton step per slot from this iteration's residuals,           |
|            | divided by the slot's trust region, clipped +-5                              |
| 39 - 77    | estimate's deviation from nominal / datasheet prior sigma, clipped +-5       |
| 78 - 116   | mask: 1 where the slot is identifiable for this arm and pose program          |
| 117        | log10 residual RMS of the delivered points [mm] (floor 1e-3)                  |
| 118        | log10 EWMA (lambda 0.2) of the residual RMS [mm]                              |
| 119        | fraction of this iteration's poses that delivered no point                    |
| 120        | temperature change (ambient + motor) / 10 K                                   |
| 121        | payload / rated payload                                                       |
| 122        | iteration / horizon                                                           |
| 123        | clearance to the nearest other arm or obstacle [m], capped at 2              |

Slot order within each block of 39: j1..j6 x (dtheta, dd, da, dalpha, dbeta), then base
(dx, dy, dz, rx, ry, rz), then tool (dx, dy, dz). Privileged block (state only, 40 per
agent): (x_true - x) / prior sigma on identifiable slots, then log10 true E_rms [mm].

Arguments (`parallel_env(...)` and `env(...)`):

| name       | default  | meaning                                                            |
|------------|----------|--------------------------------------------------------------------|
| scenario   | required | a scenario YAML path or a LoadedScenario                           |
| episode    | 0        | the episode of the first reset() without a seed                    |
| workspace  | "auto"   | "auto": the cell's FCL world; None: no collision/occlusion checks  |
| max_cycles | None     | cut episodes shorter than the scenario's iterations                |
| render_mode| None     | no rendering is offered                                            |

Infos per agent after each step: iteration, e_rms_mm (true validation error after the
update), e_before_mm, trust_excess, skipped_collision, lost_occlusion, lost_tracker,
delivered, clearance_m — for the iteration the step closed.

Version history:

| version | change                                   |
|---------|------------------------------------------|
| v0      | first release (fleetcal 0.1)             |
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pettingzoo
from gymnasium import spaces
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.env import AECEnv, ParallelEnv

from fleetcal.cells.calibration_cell import PRIV_DIM, CalibrationCell
from fleetcal.cells.calibration_mdp import DEV_CLIP, OBS_DIM, P_MAX, STEP_CLIP
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario

ENV_ID = "fleetcal/work_cell_v0"


# Bounds of the 7 globals: log10 residual and its EWMA (floor 1e-3 mm), lost fraction,
# temperature change / 10 K, payload fraction, iteration fraction, clearance (capped 2 m).
GLOBAL_LOW = (-3.0, -3.0, 0.0, -np.inf, 0.0, 0.0, 0.0)
GLOBAL_HIGH = (np.inf, np.inf, 1.0, np.inf, np.inf, 1.0, 2.0)


def observation_space() -> spaces.Box:
    low = np.concatenate(
        [np.full(P_MAX, -STEP_CLIP), np.full(P_MAX, -DEV_CLIP), np.zeros(P_MAX), GLOBAL_LOW]
    )
    high = np.concatenate(
        [np.full(P_MAX, STEP_CLIP), np.full(P_MAX, DEV_CLIP), np.ones(P_MAX), GLOBAL_HIGH]
    )
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


class WorkCellEnv(ParallelEnv):
    """Parallel env over one CalibrationCell (see the module docstring)."""

    metadata: ClassVar[dict] = {
        "name": "work_cell_v0",
        "render_modes": [],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | LoadedScenario,
        episode: int = 0,
        workspace: Any = "auto",
        max_cycles: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        loaded = scenario if isinstance(scenario, LoadedScenario) else load_scenario(scenario)
        if render_mode is not None:
            raise ValueError("work_cell_v0 has no render modes")
        self.render_mode = None
        self.cell = CalibrationCell(loaded, episode, workspace)
        self.possible_agents = list(self.cell.agent_ids)
        self.agents: list[str] = []
        self.max_cycles = max_cycles
        self._obs_space = {a: observation_space() for a in self.possible_agents}
        self._act_space = {
            a: spaces.Box(-1.0, 1.0, (P_MAX,), dtype=np.float32) for a in self.possible_agents
        }
        n = self.cell.n_agents * (OBS_DIM + PRIV_DIM)
        self.state_space = spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space[agent]

    def _horizon(self) -> int:
        h = self.cell.horizon
        return h if self.max_cycles is None else min(h, int(self.max_cycles))

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """seed = the scenario's episode number (None: the next episode)."""
        episode = seed
        if options and "episode" in options:
            episode = int(options["episode"])
        obs = self.cell.reset(episode)
        self.agents = list(self.possible_agents)
        self._steps = 0
        return self._split(obs), {a: {"episode": self.cell.episode} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("all agents are done; call reset()")
        act = np.zeros((self.cell.n_agents, P_MAX))
        for i, a in enumerate(self.possible_agents):
            if a in actions and actions[a] is not None:
                act[i] = np.asarray(actions[a], float).reshape(P_MAX)
        obs, rew, term, trunc, infos = self.cell.step(act)
        self._steps += 1
        if self._steps >= self._horizon():
            trunc = np.ones_like(trunc)
        ids = self.possible_agents
        out = (
            self._split(obs),
            {a: float(rew[i]) for i, a in enumerate(ids)},
            {a: bool(term[i]) for i, a in enumerate(ids)},
            {a: bool(trunc[i]) for i, a in enumerate(ids)},
            {a: infos[i] for i, a in enumerate(ids)},
        )
        if trunc.any() or term.any():
            self.agents = []
        return out

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        return self.cell.state()

    def render(self) -> None:
        return None

    def close(self) -> None:
        return None


def parallel_env(scenario: str | Path | LoadedScenario, **kwargs: Any) -> WorkCellEnv:
    return WorkCellEnv(scenario, **kwargs)


def env(scenario: str | Path | LoadedScenario, **kwargs: Any) -> AECEnv:
    return parallel_to_aec(parallel_env(scenario, **kwargs))


raw_env = parallel_env

if ENV_ID.replace("_v", "-v") not in pettingzoo.parallel_registry:
    pettingzoo.register("parallel", ENV_ID, entry_point=f"{__name__}:parallel_env")
    pettingzoo.register("aec", ENV_ID, entry_point=f"{__name__}:env")
