"""The supervised warm start: the forget mapping and its inverse, the windowed costs, the
interpolated cost, a fit that learns a feature-dependent forget, and `fleetcal train` with it."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from fleetcal.cells.steered_ekf import SteeredEKF
from fleetcal.cells.steered_mdp import OBS_DIM, steering
from fleetcal.policies import forget_imitation as fi
from fleetcal.policies.policy_checkpoint import load_actor
from fleetcal.policies.steering_actor import SteeringMLPModel
from fleetcal.policies.training import load_train_config, train


@pytest.mark.parametrize("base", [0.0, 0.15])
@pytest.mark.parametrize("forget", [0.0, 0.07, 0.15, 0.25, 0.6])
def test_action_for_inverts_the_env_mapping(base: float, forget: float) -> None:
    if base == 0.0 and forget < base:
        pytest.skip("no forget below a zero base")
    a = fi.action_for(forget, base) if base > 0 or forget > 0 else 0.0
    action = np.zeros((1, 5))
    action[0, fi.FORGET_ACTION] = a
    stub = SteeredEKF.__new__(SteeredEKF)  # only _forget's arithmetic, on plain data
    stub.x = np.zeros((1, 1))
    stub.tuning = type("T", (), {"forget": base})()
    assert SteeredEKF._forget(stub, steering(action))[0] == pytest.approx(forget, abs=1e-12)
    assert float(fi.forget_of(torch.tensor([a]), base)[0]) == pytest.approx(forget, abs=1e-6)


def test_zero_action_is_the_base_forget() -> None:
    assert float(fi.forget_of(torch.zeros(1, dtype=torch.float64), 0.15)[0]) == 0.15
    assert fi.action_for(0.15, 0.15) == 0.0


def test_windowed_costs_stay_inside_their_episode() -> None:
    err = np.array([[[1.0], [3.0], [5.0], [10.0], [20.0], [7.0]]])  # K=1, T=6, R=1
    done = np.array([[False], [False], [True], [False], [True], [False]])
    cost, complete = fi.windowed_costs(err, done, horizon=2)
    assert cost[0, :5, 0].tolist() == [2.0, 4.0, 5.0, 15.0, 20.0]
    assert complete[:, 0].tolist() == [True] * 5 + [False]  # the last episode never finished


def test_interpolated_cost_is_linear_between_grid_points_and_flat_beyond() -> None:
    grid = torch.tensor([0.0, 0.1, 0.3])
    cost = torch.tensor([[2.0, 1.0, 3.0]]).repeat(5, 1)
    f = torch.tensor([0.0, 0.05, 0.2, 0.3, 0.9])
    out = fi.interpolated_cost(f, grid, cost)
    assert out.tolist() == pytest.approx([2.0, 1.5, 2.0, 3.0, 3.0])


def _actor(obs_dim: int) -> MLPModel:
    obs = TensorDict({"policy": torch.zeros(2, obs_dim)}, batch_size=[2])
    return SteeringMLPModel(
        obs,
        {"actor": ["policy"]},
        "actor",
        5,
        hidden_dims=[32, 32],
        activation="elu",
        distribution_cfg={
            "class_name": "rsl_rl.modules.distribution:GaussianDistribution",
            "init_std": 0.1,
        },
    )


def test_fit_learns_a_feature_dependent_forget_and_leaves_the_other_knobs_at_zero() -> None:
    rng = np.random.default_rng(0)
    n = 4000
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    fault = obs[:, 0] > 0  # one feature says which regime the sample is in
    grid = np.array([0.0, 0.15, 0.3])
    cost = np.where(fault[:, None], [1.2, 1.0, 0.8], [0.8, 1.0, 1.2])  # fault: forget more
    obs[:, list(fi.PREV_ACTION_FEATURES)] = 0.0
    data = fi.ForgetData(obs, np.arange(n) // 20, cost, grid)
    actor = _actor(OBS_DIM)
    stats = fi.fit_actor(actor, data, fi.ImitationConfig(epochs=30), 0.15, 0, lambda s: None)
    assert stats["held_out_cost"] < 0.9 < stats["held_out_best_constant"]
    with torch.no_grad():
        out = actor(TensorDict({"policy": torch.from_numpy(obs)}, batch_size=[n]))
    f = fi.forget_of(out[:, fi.FORGET_ACTION], 0.15).numpy()
    assert f[fault].mean() > 0.25 and f[~fault].mean() < 0.05
    others = [i for i in range(5) if i != fi.FORGET_ACTION]
    assert torch.all(out[:, others] == 0.0)
    first = next(m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear))
    assert torch.all(first.weight[:, list(fi.PREV_ACTION_FEATURES)] == 0.0)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"training\.imitation: unknown key"):
        fi.ImitationConfig.from_dict({"stepz": 3})
    with pytest.raises(ValueError, match=r"training\.imitation\.forgets"):
        fi.ImitationConfig.from_dict({"forgets": [0.1, 1.5]})


@pytest.mark.slow
def test_train_with_a_warm_start_exports_a_forget_only_policy(tmp_path: Path) -> None:
    cfg = copy.deepcopy(load_train_config())
    cfg["runner"]["actor"]["hidden_dims"] = [16, 16]
    cfg["training"].update(
        {
            "arms_per_cell": [1, 2],
            "baseline_steps": 10,
            "estimator": "mhe_fading",
            "imitation": {"steps": 25, "horizon": 5, "epochs": 3, "forgets": [0.0, 0.15, 0.3]},
        }
    )
    cfg["regimes"] = {"horizon": [8, 10], "validation_count": 5}
    lines: list[str] = []
    res = train(cfg, iterations=0, log_dir=tmp_path / "run", log=lines.append)
    assert any(s.startswith("imitation: held-out cost") for s in lines), lines
    policy, meta = load_actor(res.checkpoint)
    assert meta["imitation"]["samples"] > 0 and meta["estimator"] == "mhe_fading"
    out = policy(torch.randn(64, policy.obs_mean.numel()))
    others = [i for i in range(out.shape[1]) if i != fi.FORGET_ACTION]
    assert torch.all(out[:, others] == 0.0)


def test_cli_names_the_file_and_field_of_a_bad_warm_start(tmp_path: Path) -> None:
    cfg = copy.deepcopy(load_train_config())
    cfg["training"]["imitation"]["stepz"] = 3
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    fleetcal = str(Path(sys.executable).with_name("fleetcal"))
    proc = subprocess.run(
        [fleetcal, "train", "--config", str(bad), "--out", str(tmp_path / "x.pt")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and "bad.yaml" in lines[0] and "training.imitation" in lines[0]
    assert "stepz" in lines[0] and not (tmp_path / "x.pt").exists()
