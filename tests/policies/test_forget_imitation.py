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


@pytest.mark.parametrize("window", [40, 20, 10, 5, 1])
def test_window_action_gives_that_window(window: int) -> None:
    a = np.zeros((1, 5))
    a[0, fi.WINDOW_ACTION] = fi.window_action(window)
    assert 40 * steering(a).window_scale[0] == pytest.approx(window, rel=1e-12)
    h = fi.window_halvings(torch.tensor([a[0, fi.WINDOW_ACTION]], dtype=torch.float64))
    assert float(h[0]) == pytest.approx(np.log2(40 / window), abs=1e-9)
    assert float(fi.window_halvings(torch.tensor([0.4]))[0]) == 0.0  # a > 0: the whole window


def test_bilinear_cost_is_exact_on_the_grid_and_linear_between() -> None:
    fgrid, hgrid = torch.tensor([0.0, 0.2]), torch.tensor([0.0, 1.0, 2.0])
    cost = torch.tensor([[1.0, 2.0, 3.0, 5.0, 6.0, 7.0]])  # forget-major: (f0: h0 h1 h2), (f1: ...)
    f = torch.tensor([0.0, 0.2, 0.1, 0.1, 0.5])
    h = torch.tensor([1.0, 2.0, 0.0, 0.5, -1.0])
    out = fi.bilinear_cost(f, h, fgrid, hgrid, cost.repeat(5, 1))
    assert out.tolist() == pytest.approx([2.0, 7.0, 3.0, 3.5, 5.0])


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


def test_fit_learns_a_feature_dependent_window_beside_the_forget() -> None:
    rng = np.random.default_rng(1)
    n = 4000
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    obs[:, list(fi.PREV_ACTION_FEATURES)] = 0.0
    fault = obs[:, 0] > 0  # a fault wants a short window, the rest the whole one
    forgets, windows = np.array([0.0, 0.15, 0.3]), np.array([40, 20, 10])
    by_window = np.where(fault[:, None], [1.2, 1.0, 0.8], [0.8, 1.0, 1.2])  # (n, 3)
    cost = np.repeat(by_window[:, None, :], 3, axis=1).reshape(n, 9)  # forget does not matter
    data = fi.ForgetData(obs, np.arange(n) // 20, cost, forgets, windows)
    actor = _actor(OBS_DIM)
    stats = fi.fit_actor(actor, data, fi.ImitationConfig(epochs=30), 0.15, 0, lambda s: None)
    assert stats["held_out_cost"] < 0.9 < stats["held_out_best_constant"]
    with torch.no_grad():
        out = actor(TensorDict({"policy": torch.from_numpy(obs)}, batch_size=[n]))
    halvings = fi.window_halvings(out[:, fi.WINDOW_ACTION]).numpy()
    assert halvings[fault].mean() > 1.5 and halvings[~fault].mean() < 0.5
    assert torch.all(out[:, [0, 1, 2]] == 0.0)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"training\.imitation: unknown key"):
        fi.ImitationConfig.from_dict({"stepz": 3})
    with pytest.raises(ValueError, match=r"training\.imitation\.forgets"):
        fi.ImitationConfig.from_dict({"forgets": [0.1, 1.5]})
    with pytest.raises(ValueError, match=r"training\.imitation\.windows"):
        fi.ImitationConfig.from_dict({"windows": [20, 10]})  # must start at the whole window
    assert fi.ImitationConfig.from_dict({"windows": [10, 40, 20]}).windows == (40, 20, 10)


@pytest.mark.slow
@pytest.mark.parametrize("windows", [None, [40, 10]])
def test_train_with_a_warm_start_exports_a_forget_only_policy(
    tmp_path: Path, windows: list[int] | None
) -> None:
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
    if windows:
        cfg["training"]["imitation"]["windows"] = windows
    cfg["regimes"] = {"horizon": [8, 10], "validation_count": 5}
    lines: list[str] = []
    res = train(cfg, iterations=0, log_dir=tmp_path / "run", log=lines.append)
    assert any(s.startswith("imitation: held-out cost") for s in lines), lines
    policy, meta = load_actor(res.checkpoint)
    assert meta["imitation"]["samples"] > 0 and meta["estimator"] == "mhe_fading"
    out = policy(torch.randn(64, policy.obs_mean.numel()))
    fitted = {fi.FORGET_ACTION} | ({fi.WINDOW_ACTION} if windows else set())
    others = [i for i in range(out.shape[1]) if i not in fitted]
    assert torch.all(out[:, others] == 0.0)
    assert bool(windows) == any(k.endswith("window_10") for k in meta["imitation"]["rollouts"])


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
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "bad.yaml" in lines[0] and "training.imitation" in lines[0]
    assert "stepz" in lines[0] and not (tmp_path / "x.pt").exists()
