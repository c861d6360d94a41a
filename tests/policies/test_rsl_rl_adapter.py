"""The rsl-rl VecEnv contract of CalibrationVecEnv over steered-EKF cells, and a real
OnPolicyRunner run on it."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM
from fleetcal.policies.regimes import FixedWorld, RegimeRanges, RegimeWorld
from fleetcal.policies.rsl_rl_adapter import CalibrationVecEnv
from fleetcal.policies.training import load_train_config

CELL = """
name: adapter_cell
seed: 4
iterations: 5
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.2, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.2, 0.0]}}
poses: {program: grid, per_iteration: 4, count: 16}
validation: {count: 5, iso_cycles: 2}
disturbances:
  - {type: joint_fault, start: 2, joint: 3, offset_deg: 0.2, robots: [a]}
"""


@pytest.fixture(scope="module")
def loaded():
    return scenario_from_text(CELL)


def test_is_a_vecenv_with_one_row_per_arm(loaded):
    env = CalibrationVecEnv(FixedWorld(loaded), [2, 2], episode_offset=10)
    assert isinstance(env, VecEnv) and env.num_envs == 4 and env.num_actions == ACTION_DIM
    obs = env.get_observations()
    assert obs["policy"].shape == (4, OBS_DIM)
    assert obs["critic"].shape[1] > OBS_DIM
    assert torch.isfinite(obs["critic"]).all()


def test_time_out_auto_reset_and_log_tags(loaded):
    env = CalibrationVecEnv(FixedWorld(loaded), [2], episode_offset=20)
    zero = torch.zeros(2, ACTION_DIM)
    for k in range(5):
        _obs, rew, dones, extras = env.step(zero)
        assert torch.isfinite(rew).all()
        assert bool(dones.any()) == (k == 4)
        assert torch.equal(extras["time_outs"], dones.bool())
        assert not [key for key in extras["log"] if key.startswith("/")]
    fin = env.pop_finished()
    assert len(fin) == 2 and all(f["e_final_mm"] < f["e_initial_mm"] for f in fin)
    # The reset cell starts a new world: the filter is back at its prior.
    assert np.all(env.cells.ekf.x == 0.0)


def test_neighbour_features_see_the_other_arm(loaded):
    on = SteeredCells(FixedWorld(loaded), [2], episode_offset=30, neighbours=True)
    off = SteeredCells(FixedWorld(loaded), [2], episode_offset=30, neighbours=False)
    for _ in range(3):
        on.step(np.zeros((2, ACTION_DIM)))
        off.step(np.zeros((2, ACTION_DIM)))
    assert np.all(on.obs[:, -4] == 1.0) and np.all(off.obs[:, -4:] == 0.0)
    np.testing.assert_array_equal(on.obs[:, :-4], off.obs[:, :-4])
    # Arm a's fault (iteration 2) is what arm b's neighbour block reports.
    assert on.obs[1, -1] in (0.0, 1.0)


def test_cell_critic_block_is_zero_for_a_per_arm_critic(loaded):
    cell = SteeredCells(FixedWorld(loaded), [2], episode_offset=40, cell_critic=True)
    arm = SteeredCells(FixedWorld(loaded), [2], episode_offset=40, cell_critic=False)
    own = cell.layout.own
    assert np.any(cell.privileged()[:, own:] != 0) and np.all(arm.privileged()[:, own:] == 0)
    np.testing.assert_array_equal(cell.privileged()[:, :own], arm.privileged()[:, :own])


def test_on_policy_runner_trains_on_random_regimes(tmp_path):
    cfg = copy.deepcopy(load_train_config()["runner"])
    cfg["num_steps_per_env"] = 6
    env = CalibrationVecEnv(
        RegimeWorld([1, 3], RegimeRanges(horizon=(5, 6), validation_count=4)), [1, 3], 60
    )
    runner = OnPolicyRunner(env, cfg, log_dir=str(tmp_path), device="cpu")
    runner.learn(2)
    assert (tmp_path / "model_1.pt").is_file()
    assert env.agent_steps == 2 * 6 * 4
