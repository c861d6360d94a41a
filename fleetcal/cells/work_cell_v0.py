"""work_cell_v0: a robot work cell calibrating itself, as a PettingZoo parallel environment.

Env card
========

| fact              | value                                                              |
|-------------------|--------------------------------------------------------------------|
| import            | `from fleetcal.cells import work_cell_v0`                          |
| registered id     | `fleetcal/work_cell_v0`, "parallel" and "aec" registries (on import) |
| API               | Parallel (`parallel_env`); AEC via `env` (parallel_to_aec)         |
| agents            | one per arm, `arm_0`, `arm_1`, ... in scenario order; the robot id  |
|                   | is `env.robot_ids[agent]` and every info's `robot_id`              |
| action space      | Box(-1, 1, (39,), float32): parameter correction / trust region;   |
|                   | outside [-1, 1] it is clipped and penalised: reward.trust_penalty  |
|                   | on the excess and reward.action_cost on the square of the raw      |
|                   | value (squash or clip a Gaussian policy's output)                  |
| observation space | Box((124,), float32), finite bounds, layout below                  |
| state space       | Box((A * (124 + 40),), float32), finite: observations, privileged  |
| reward            | scenario `reward.kind`: multi_objective, sparse or time_weighted   |
| truncation        | after the scenario's `iterations` steps; never terminates          |
| seeding           | `reset(seed=s)` is episode s of the scenario, the world that       |
|                   | `fleetcal run` episode s sees (SeedSequence(seed, spawn_key=(s,))) |
|                   | and resets after it without a seed run s + k 2^32 (k = 1, 2, ...): |
|                   | each seed a stream of its own, so vector envs seeded s, s + 1, ... |
|                   | never share a world; seeds are whole numbers 0 to 2^32 - 1         |
| determinism       | same scenario + seed + actions -> same everything                  |
| render modes      | rgb_array (960x640 through dm_control), human (matplotlib window)  |
| pickling          | pickle, cloudpickle and deepcopy (the FCL world is rebuilt)        |
| simulation        | fleetcal.cells.calibration_cell.CalibrationCell (MuJoCo twin, FCL  |
|                   | workspace, tracker, shared disturbances); this module adapts it    |

Make: `pettingzoo.make("parallel", "fleetcal/work_cell_v0", scenario="scenarios/x.yaml")`;
`work_cell_v0.parallel_env()` with no arguments is the quickstart cell (one UR5).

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
Bounds: the blocks above are clipped as stated; the globals to
calibration_mdp.GLOBAL_BOUNDS (log10 mm in [-3, 3], temperature change / 10 K in [-20, 20],
payload fraction in [0, 10]); the env clips observation and state into their spaces.

Arguments (`parallel_env(...)` and `env(...)`):

| name       | default  | meaning                                                            |
|------------|----------|--------------------------------------------------------------------|
| scenario   | quickstart | a scenario YAML path or a LoadedScenario                         |
| episode    | 0        | the episode of the first reset() without a seed                    |
| workspace  | "auto"   | "auto": the cell's FCL world; None: no collision/occlusion checks  |
| max_cycles | None     | cut episodes shorter than the scenario's iterations                |
| render_mode| None     | "rgb_array" or "human"                                             |

Infos per agent after each step: iteration, e_rms_mm (true validation error after the
update), e_before_mm, trust_excess, skipped_collision, lost_occlusion, lost_tracker,
delivered, clearance_m — for the iteration the step closed.

Version history:

| version | change                                   |
|---------|------------------------------------------|
| v0      | first release (fleetcal 0.1)             |
| v0      | agents `arm_<i>`, finite bounds, render, pickle, default scenario |
"""

from __future__ import annotations

import numbers
from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
import pettingzoo
from gymnasium import spaces
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.env import AECEnv, ParallelEnv

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import (
    DEV_CLIP,
    GLOBAL_BOUNDS,
    P_MAX,
    RESIDUAL_FLOOR_MM,
    observation_bounds,
)
from fleetcal.cells.scenario_catalog import scenarios_dir
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario

ENV_ID = "fleetcal/work_cell_v0"
AGENT_PREFIX = "arm"


def observation_space() -> spaces.Box:
    low, high = observation_bounds()
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def state_bounds(n_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """Every agent's observation bounds, then its privileged block: parameter error clipped
    +-DEV_CLIP per slot and log10 true E_rms [mm] within the residual feature's bounds."""
    o_lo, o_hi = observation_bounds()
    e_lo, e_hi = GLOBAL_BOUNDS[0][1:]
    p_lo = np.concatenate([np.full(P_MAX, -DEV_CLIP), [max(e_lo, np.log10(RESIDUAL_FLOOR_MM))]])
    p_hi = np.concatenate([np.full(P_MAX, DEV_CLIP), [e_hi]])
    return (
        np.concatenate([np.tile(o_lo, n_agents), np.tile(p_lo, n_agents)]),
        np.concatenate([np.tile(o_hi, n_agents), np.tile(p_hi, n_agents)]),
    )


EPISODE_STRIDE = 2**32  # the episodes a seed's stream steps by (reset docstring)


def episode_seed_value(seed: object) -> int:
    """A reset seed as the episode number it names: a whole number 0 to 2^32 - 1 (a float or
    a bool would silently name another episode; numpy integers are fine)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise ValueError(f"seed must be a whole number 0 to 2**32 - 1, got {seed!r}")
    if not 0 <= int(seed) < EPISODE_STRIDE:
        raise ValueError(f"seed must be 0 to 2**32 - 1, got {seed}")
    return int(seed)


class WorkCellEnv(ParallelEnv):
    """Parallel env over one CalibrationCell (see the module docstring)."""

    metadata: ClassVar[dict] = {
        "name": "work_cell_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | LoadedScenario | None = None,
        episode: int = 0,
        workspace: Any = "auto",
        max_cycles: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if scenario is None:
            scenario = scenarios_dir() / "quickstart.yaml"
        loaded = scenario if isinstance(scenario, LoadedScenario) else load_scenario(scenario)
        if render_mode not in (None, *self.metadata["render_modes"]):
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode must be None or one of {modes}, not {render_mode!r}")
        self.render_mode = render_mode
        self._renderer: Any = None
        self._figure: Any = None
        self.cell = CalibrationCell(loaded, episode, workspace)
        self.possible_agents = [f"{AGENT_PREFIX}_{i}" for i in range(self.cell.n_agents)]
        self.robot_ids = dict(zip(self.possible_agents, self.cell.agent_ids, strict=True))
        self.agents: list[str] = []
        if max_cycles is not None and (
            isinstance(max_cycles, bool) or not isinstance(max_cycles, numbers.Integral)
            or max_cycles < 1
        ):  # fmt: skip
            raise ValueError(f"max_cycles must be a whole number >= 1 or None, got {max_cycles!r}")
        self.max_cycles = max_cycles
        self._obs_space = {a: observation_space() for a in self.possible_agents}
        self._act_space = {
            a: spaces.Box(-1.0, 1.0, (P_MAX,), dtype=np.float32) for a in self.possible_agents
        }
        lo, hi = state_bounds(self.cell.n_agents)
        self.state_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32))
        self._obs_lo, self._obs_hi = (b.astype(np.float32) for b in observation_bounds())
        self._steps = 0
        self._stream: tuple[int, int] | None = None  # (seed, resets since) after reset(seed)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self._obs_space:
            raise KeyError(
                f"unknown agent {agent!r}; this cell's agents are {self.possible_agents} "
                "(robot ids are in infos[agent]['robot_id'])"
            )
        return agent

    def _horizon(self) -> int:
        h = self.cell.horizon
        return h if self.max_cycles is None else min(h, int(self.max_cycles))

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """seed = the scenario's episode number; None: the next one of the last seed's stream
        (seed + k * EPISODE_STRIDE), or of the constructor's episodes if never seeded."""
        episode = None
        if seed is not None:
            self._stream = (episode_seed_value(seed), 0)
            episode = self._stream[0]
        elif self._stream is not None:
            base, k = self._stream[0], self._stream[1] + 1
            self._stream = (base, k)
            episode = base + k * EPISODE_STRIDE
        if options and "episode" in options:
            episode = int(options["episode"])
        obs = self.cell.reset(episode)
        self.agents = list(self.possible_agents)
        self._steps = 0
        infos = {
            a: {"episode": self.cell.episode, "robot_id": self.robot_ids[a]} for a in self.agents
        }
        return self._split(obs), infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("all agents are done; call reset()")
        unknown = sorted(set(actions) - set(self.possible_agents))
        if unknown:
            raise ValueError(
                f"actions for unknown agent(s) {unknown}; this cell's agents are "
                f"{self.possible_agents} (robot ids are in infos[agent]['robot_id'])"
            )
        missing = [a for a in self.agents if a not in actions]
        if missing:  # a policy loop that drops an agent would otherwise go unnoticed
            raise ValueError(
                f"actions are missing for agent(s) {missing}; give every live agent one "
                "(zeros, or None, leave its estimate where it is)"
            )
        act = np.zeros((self.cell.n_agents, P_MAX))
        for i, a in enumerate(self.possible_agents):
            if a in actions and actions[a] is not None:
                given = np.asarray(actions[a], float)
                if given.size != P_MAX:
                    raise ValueError(
                        f"actions[{a!r}] has shape {given.shape}; expected ({P_MAX},), "
                        f"action_space({a!r})"
                    )
                act[i] = given.reshape(P_MAX)
                if not np.isfinite(act[i]).all():
                    raise ValueError(f"actions[{a!r}] is not finite (NaN or inf)")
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
            {a: {**infos[i], "robot_id": self.robot_ids[a]} for i, a in enumerate(ids)},
        )
        if trunc.any() or term.any():
            self.agents = []
        return out

    def _split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = np.clip(obs, self._obs_lo, self._obs_hi)
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        return np.clip(self.cell.state(), self.state_space.low, self.state_space.high)

    def render(self) -> np.ndarray | None:
        """rgb_array: (640, 960, 3) uint8 of the cell (render_scene.py); human: the same picture
        in a matplotlib window (any backend; headless Agg draws it off screen)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        from fleetcal.cells.render_scene import cell_frame, renderer_for

        if self._renderer is None:
            self._renderer = renderer_for(self.cell.loaded)
        frame = cell_frame(self._renderer, self.cell)
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt

        if self._figure is None:
            self._figure = plt.figure(figsize=(9.6, 6.4))
            self._image = self._figure.add_axes((0, 0, 1, 1)).imshow(frame)
            self._figure.axes[0].set_axis_off()
        self._image.set_data(frame)
        self._figure.canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
        self._renderer = None

    def __getstate__(self) -> dict:
        """A GL context and a window do not pickle: the copy renders with its own."""
        state = self.__dict__.copy()
        state.update(_renderer=None, _figure=None)
        state.pop("_image", None)
        return state


def parallel_env(scenario: str | Path | LoadedScenario | None = None, **kwargs: Any) -> WorkCellEnv:
    return WorkCellEnv(scenario, **kwargs)


def env(scenario: str | Path | LoadedScenario | None = None, **kwargs: Any) -> AECEnv:
    return parallel_to_aec(parallel_env(scenario, **kwargs))


raw_env = parallel_env

if ENV_ID.replace("_v", "-v") not in pettingzoo.parallel_registry:
    pettingzoo.register("parallel", ENV_ID, entry_point=f"{__name__}:parallel_env")
    pettingzoo.register("aec", ENV_ID, entry_point=f"{__name__}:env")
