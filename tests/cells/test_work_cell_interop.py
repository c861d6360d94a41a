"""work_cell_v0 in the wider ecosystem: PettingZoo's max_cycles, render and state tests,
SuperSuit's normalize_obs_v0 and concat_vec_envs_v1, pickle / cloudpickle / deepcopy with the
FCL world, and gymnasium's AsyncVectorEnv over the single-arm view."""

from __future__ import annotations

import copy
import pickle
import sys

import cloudpickle
import gymnasium
import numpy as np
import pytest
import supersuit as ss
from pettingzoo.test import max_cycles_test, render_test, state_test

from fleetcal.cells import work_cell_v0
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.collision_world import CollisionWorld
from fleetcal.cells.single_arm_env import ENV_ID, SingleArmEnv

_cache: dict = {}


def _cell(n: int = 2):
    if n not in _cache:
        _cache[n] = grid_cell(
            n_robots=n, spacing_m=1.2, iterations=3, validation=3, pose_count=8, per_iteration=4
        )
    return _cache[n]


def _zeros(env) -> dict:
    return {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}


def test_default_scenario_names_and_bounds() -> None:
    env = work_cell_v0.parallel_env()  # the quickstart, one UR5
    assert env.possible_agents == ["arm_0"] and env.robot_ids == {"arm_0": "r0"}
    for space in (env.observation_space("arm_0"), env.state_space):
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    obs, _ = env.reset(seed=0)
    assert env.observation_space("arm_0").contains(obs["arm_0"])
    assert env.state_space.contains(env.state())


def test_max_cycles() -> None:
    max_cycles_test(work_cell_v0)  # parallel_env(max_cycles=4) and env(...): the quickstart


def test_render_rgb_array_and_human(monkeypatch) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")
    render_test(
        lambda render_mode=None: work_cell_v0.env(scenario=_cell(2), render_mode=render_mode)
    )
    env = work_cell_v0.parallel_env(scenario=_cell(2), render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (640, 960, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a picture, not a blank buffer
    with pytest.raises(ValueError, match="render_mode"):
        work_cell_v0.parallel_env(scenario=_cell(2), render_mode="ansi")


def test_state() -> None:
    state_test(work_cell_v0.env(scenario=_cell(2)), work_cell_v0.parallel_env(scenario=_cell(2)), 3)


def test_supersuit_normalize_obs() -> None:
    env = ss.normalize_obs_v0(work_cell_v0.parallel_env(scenario=_cell(2)), env_min=-1, env_max=1)
    obs, _ = env.reset(seed=1)
    for _ in range(2):
        for o in obs.values():
            assert np.all(np.isfinite(o)) and o.min() >= -1 - 1e-6 and o.max() <= 1 + 1e-6
        obs, *_ = env.step(_zeros(env))


def test_supersuit_concat_vec_envs_in_worker_processes() -> None:
    """Two copies of a 2-arm cell (with its FCL world) shipped to a worker by cloudpickle."""
    vec = ss.pettingzoo_env_to_vec_env_v1(work_cell_v0.parallel_env(scenario=_cell(2)))
    envs = ss.concat_vec_envs_v1(vec, 2, num_cpus=1, base_class="gymnasium")
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (4, envs.observation_space.shape[0])
        obs, rew, *_ = envs.step(np.zeros((4, *envs.action_space.shape), np.float32))
        assert obs.shape[0] == 4 and np.all(np.isfinite(rew))
    finally:
        envs.close()


@pytest.mark.parametrize("how", ["pickle", "cloudpickle", "deepcopy"])
def test_copies_keep_the_collision_world_and_the_episode(how: str) -> None:
    env = work_cell_v0.parallel_env(scenario=_cell(2))
    assert isinstance(env.cell.workspace, CollisionWorld)
    env.reset(seed=4)
    copier = {
        "pickle": lambda e: pickle.loads(pickle.dumps(e)),
        "cloudpickle": lambda e: cloudpickle.loads(cloudpickle.dumps(e)),
        "deepcopy": copy.deepcopy,
    }[how]
    twin = copier(env)
    assert isinstance(twin.cell.workspace, CollisionWorld)
    assert twin.cell.workspace is not env.cell.workspace
    act = {a: np.full(env.action_space(a).shape, 0.3, np.float32) for a in env.agents}
    a_obs, a_rew, *_ = env.step(act)
    b_obs, b_rew, *_ = twin.step(act)
    for a in env.possible_agents:
        np.testing.assert_array_equal(a_obs[a], b_obs[a])
        assert a_rew[a] == b_rew[a]
    q = np.zeros((2, 4, 6))
    for got, want in zip(twin.cell.workspace.check(q), env.cell.workspace.check(q), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.skipif(sys.platform != "linux", reason="fork-server start method on Linux")
def test_gymnasium_async_vector_env_over_single_arm_view() -> None:
    one = _cell(1)
    envs = gymnasium.vector.AsyncVectorEnv([lambda: SingleArmEnv(one)] * 2)
    try:
        obs, infos = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 124) and list(infos["episode"]) == [0, 1]
        obs, rew, term, _, _ = envs.step(np.zeros((2, 39), np.float32))
        assert np.all(np.isfinite(rew)) and not term.any()
    finally:
        envs.close()
    assert gymnasium.spec(ENV_ID).entry_point.endswith(":SingleArmEnv")
