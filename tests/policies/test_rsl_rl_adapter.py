"""The rsl-rl VecEnv contract of CalibrationVecEnv, and a real OnPolicyRunner smoke run."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from fleetcal.cells.calibration_cell import PRIV_DIM
from fleetcal.cells.calibration_mdp import OBS_DIM, P_MAX
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.policies.rsl_rl_adapter import CalibrationVecEnv
from fleetcal.policies.training import load_train_config, train

HORIZON = 4
TINY = f"""
name: tiny_two_arm
seed: 3
iterations: {HORIZON}
cell:
  robots:
    - {{id: ur5, model: ur5, base: {{position_m: [0.0, -1.5, 0.0]}}}}
    - {{id: irb120, model: irb120, base: {{position_m: [0.0, 1.5, 0.0]}}}}
poses: {{program: grid, per_iteration: 8, count: 16}}
validation: {{count: 3, iso_cycles: 2}}
"""


@pytest.fixture(scope="module")
def loaded():
    return scenario_from_text(TINY)


@pytest.fixture
def env(loaded):
    return CalibrationVecEnv(loaded, num_cells=2, episode_offset=500)


def zeros(env: CalibrationVecEnv) -> torch.Tensor:
    return torch.zeros(env.num_envs, env.num_actions)


def test_is_a_vecenv_with_rows_cells_times_arms(env):
    assert isinstance(env, VecEnv)
    assert env.num_envs == 4 and env.num_actions == P_MAX
    assert env.max_episode_length == HORIZON
    obs = env.get_observations()
    assert obs.batch_size == torch.Size([4])
    assert obs["policy"].shape == (4, OBS_DIM) and obs["policy"].dtype == torch.float32
    assert obs["critic"].shape == (4, OBS_DIM + PRIV_DIM)
    assert torch.equal(obs["critic"][:, :OBS_DIM], obs["policy"])
    o, r, d, extras = env.step(zeros(env))
    assert r.shape == (4,) and d.shape == (4,) and extras["time_outs"].shape == (4,)
    assert "/calibration/e_rms_mm" in extras["log"]
    assert torch.isfinite(o["critic"]).all()


def test_time_out_and_auto_reset(env):
    first_episodes = env.episode_ids.copy()
    for k in range(HORIZON):
        _, _, dones, extras = env.step(zeros(env))
        if k < HORIZON - 1:
            assert not dones.any() and not extras["time_outs"].any()
    assert dones.all() and extras["time_outs"].all()  # the cell only ever times out
    assert "/calibration/final_e_rms_mm" in extras["log"]
    assert all(c.iteration == 0 for c in env.cells)
    assert torch.equal(env.episode_length_buf, torch.zeros(4, dtype=torch.long))
    # Fresh worlds: cell index x episode counter, never repeated.
    assert set(env.episode_ids).isdisjoint(first_episodes)
    assert len(set(env.episode_ids) | set(first_episodes)) == 4
    assert len(env.pop_finished()) == 4


def test_terminations_are_not_time_outs(env, monkeypatch):
    cell = env.cells[1]
    real_step = cell.step

    def terminating_step(actions):
        obs, r, _term, trunc, infos = real_step(actions)
        return obs, r, np.array([True, False]), trunc, infos

    monkeypatch.setattr(cell, "step", terminating_step)
    _, _, dones, extras = env.step(zeros(env))
    assert dones.tolist() == [0, 0, 1, 1]
    assert extras["time_outs"].tolist() == [False, False, False, True]
    assert env.cells[1].iteration == 0 and env.cells[0].iteration == 1


def test_randomised_episode_length_buf_is_honoured(env):
    # What OnPolicyRunner.learn(init_at_random_ep_len=True) does; rows of a cell may differ.
    env.episode_length_buf[:] = torch.tensor([2, 1, 0, 0])
    _, _, d1, _ = env.step(zeros(env))
    assert env.episode_length_buf.tolist() == [3, 3, 1, 1]  # cell 0 took its rows' maximum
    _, _, d2, ex = env.step(zeros(env))
    assert d1.tolist() == [0, 0, 0, 0]
    assert d2.tolist() == [1, 1, 0, 0] and ex["time_outs"].tolist() == [True, True, False, False]
    assert env.cells[0].iteration == 0 and env.cells[1].iteration == 2


def test_actions_move_the_estimate_within_the_trust_region(env):
    x0 = env.cells[0].x.copy()
    env.step(torch.full((env.num_envs, P_MAX), 3.0))
    dx = env.cells[0].x - x0
    trust = env.cells[0].stacked.trust
    mask = env.cells[0].stacked.mask
    assert np.allclose(np.abs(dx[mask]), trust[mask]) and np.all(dx[~mask] == 0)


def test_on_policy_runner_trains_two_iterations(tmp_path):
    cfg = load_train_config()
    cfg["runner"]["num_steps_per_env"] = HORIZON
    cfg["pretrain"].update(episodes_per_cell=1, epochs=2)
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(TINY)
    t0 = time.perf_counter()
    out = tmp_path / "policy.pt"
    res = train(scenario, iterations=2, cells=2, out=out, config=cfg, log=lambda s: None)
    assert time.perf_counter() - t0 < 60
    assert out.is_file() and out.stat().st_size < 2 * 1024 * 1024
    assert len(res.history) == 2 and all(h["episodes"] > 0 for h in res.history)


def test_on_policy_runner_accepts_the_adapter_directly(loaded):
    cfg = load_train_config()["runner"]
    cfg["num_steps_per_env"] = 3
    env = CalibrationVecEnv(loaded, num_cells=2, episode_offset=900)
    runner = OnPolicyRunner(env, cfg, log_dir=None, device="cpu")
    runner.learn(2, init_at_random_ep_len=True)
    assert runner.current_learning_iteration == 1
    assert (env.episode_length_buf < HORIZON).all()
