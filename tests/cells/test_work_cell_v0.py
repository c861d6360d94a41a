"""work_cell_v0 passes PettingZoo's own API, parallel-API and seed tests for a 1-, 4- and
16-arm cell, and is registered with pettingzoo."""

from __future__ import annotations

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import api_test, parallel_api_test, seed_test

from fleetcal.cells import work_cell_v0
from fleetcal.cells.calibration_mdp import OBS_DIM, P_MAX
from fleetcal.cells.cell_layouts import grid_cell

CELLS = {
    "quickstart_1": dict(n_robots=1),
    "cell_4": dict(n_robots=4, spacing_m=1.2),
    "cell_16": dict(n_robots=16, spacing_m=1.3),
}
_cache: dict = {}


def _loaded(name: str):
    if name not in _cache:
        _cache[name] = grid_cell(
            iterations=2, validation=3, pose_count=8, per_iteration=4, **CELLS[name]
        )
    return _cache[name]


@pytest.mark.parametrize("name", list(CELLS))
def test_parallel_api(name: str) -> None:
    parallel_api_test(work_cell_v0.parallel_env(scenario=_loaded(name)), num_cycles=3)


@pytest.mark.parametrize("name", list(CELLS))
def test_aec_api(name: str) -> None:
    api_test(work_cell_v0.env(scenario=_loaded(name)), num_cycles=3)


@pytest.mark.parametrize("name", list(CELLS))
def test_seed(name: str) -> None:
    seed_test(lambda: work_cell_v0.env(scenario=_loaded(name)), num_cycles=3)


def test_parallel_seed_4_arms() -> None:
    from pettingzoo.test.seed_test import parallel_seed_test

    parallel_seed_test(lambda: work_cell_v0.parallel_env(scenario=_loaded("cell_4")), 2)


def test_spaces_state_and_metadata() -> None:
    env = work_cell_v0.parallel_env(scenario=_loaded("cell_4"))
    assert env.metadata["name"] == "work_cell_v0"
    assert env.possible_agents == ["arm_0", "arm_1", "arm_2", "arm_3"]
    assert env.robot_ids == {"arm_0": "r0", "arm_1": "r1", "arm_2": "r2", "arm_3": "r3"}
    obs, infos = env.reset(seed=3)
    assert infos["arm_0"]["episode"] == 3 and infos["arm_1"]["robot_id"] == "r1"
    for a in env.agents:
        assert env.observation_space(a).shape == (OBS_DIM,)
        assert env.action_space(a).shape == (P_MAX,)
        assert env.observation_space(a).contains(obs[a])
    assert env.state().shape == env.state_space.shape
    same, _ = env.reset(seed=3)
    np.testing.assert_array_equal(same["arm_2"], obs["arm_2"])


def test_registered_with_pettingzoo() -> None:
    par = pettingzoo.make("parallel", work_cell_v0.ENV_ID, scenario=_loaded("quickstart_1"))
    assert isinstance(par, work_cell_v0.WorkCellEnv)
    aec = pettingzoo.make("aec", work_cell_v0.ENV_ID, scenario=_loaded("quickstart_1"))
    assert isinstance(aec, pettingzoo.AECEnv)


def test_bad_actions_are_refused_and_leave_the_episode_as_it_was() -> None:
    env = work_cell_v0.parallel_env(_loaded("quickstart_1"))
    env.reset(seed=0)
    agent = env.possible_agents[0]
    with pytest.raises(ValueError, match="is not finite"):
        env.step({agent: np.full(P_MAX, np.nan)})
    with pytest.raises(ValueError, match=r"unknown agent\(s\) \['r0'\]"):
        env.step({"r0": np.zeros(P_MAX)})
    with pytest.raises(ValueError, match=rf"actions are missing for agent\(s\) \['{agent}'\]"):
        env.step({})  # a dropped agent is not a silent zero action
    for wrong, shape in ((np.zeros(3), r"\(3,\)"), (0.5, r"\(\)")):
        with pytest.raises(ValueError, match=rf"actions\['{agent}'\] has shape {shape}; expected"):
            env.step({agent: wrong})
    for space in (env.observation_space, env.action_space):
        with pytest.raises(KeyError, match=r"unknown agent 'r0'; this cell's agents are"):
            space("r0")
    _, rew, *_ = env.step({agent: np.zeros(P_MAX)})
    assert np.isfinite(rew[agent])


def test_each_seed_runs_a_stream_of_its_own() -> None:
    """Vector envs seed sub-env i with seed + i and auto-reset without a seed: the streams
    must not run into each other (episode s + 1 of seed s would be seed s + 1's first)."""
    envs = [work_cell_v0.parallel_env(_loaded("quickstart_1"), max_cycles=1) for _ in range(3)]
    seen = []
    for i, env in enumerate(envs):
        _, infos = env.reset(seed=i)
        episodes = [infos["arm_0"]["episode"]]
        for _ in range(3):
            episodes.append(env.reset()[1]["arm_0"]["episode"])
        seen.append(episodes)
    assert seen[0] == [0, 2**32, 2 * 2**32, 3 * 2**32]
    assert seen[1][0] == 1 and seen[2][0] == 2  # reset(seed=s) is still episode s
    flat = [e for row in seen for e in row]
    assert len(set(flat)) == len(flat)
    assert envs[0].reset(seed=0)[1]["arm_0"]["episode"] == 0  # a new seed restarts its stream


@pytest.mark.parametrize("seed", [1.5, True, -1, 2**32, "3"])
def test_a_seed_that_names_no_episode_is_refused(seed) -> None:
    env = work_cell_v0.parallel_env(_loaded("quickstart_1"))
    with pytest.raises(ValueError, match="seed must be"):
        env.reset(seed=seed)
    assert env.reset(seed=np.int64(3))[1]["arm_0"]["episode"] == 3


@pytest.mark.parametrize("cycles", [0, -1, "5", 2.5, True])
def test_max_cycles_that_cut_no_episode_are_refused(cycles) -> None:
    with pytest.raises(ValueError, match="max_cycles must be a whole number >= 1 or None"):
        work_cell_v0.parallel_env(_loaded("quickstart_1"), max_cycles=cycles)


def test_an_action_is_the_parameter_step_and_the_observation_holds_the_gauss_newton_one():
    """README: a zero action leaves the estimate where it is (no filter runs underneath);
    acting with obs[:39] takes the Gauss-Newton step."""
    errors = {}
    for policy in ("zero", "gauss_newton"):
        env = work_cell_v0.parallel_env()
        obs, _ = env.reset(seed=0)
        a = env.agents[0]
        first = env.cell.trace_mm[0, 0]
        act = None if policy == "zero" else obs[a][:P_MAX]
        _, _, _, _, infos = env.step({a: act})
        errors[policy] = (first, infos[a]["e_rms_mm"])
    first, after_zero = errors["zero"]
    assert abs(after_zero - first) < 0.05 * first  # drift and noise only
    assert errors["gauss_newton"][1] < 0.5 * first
