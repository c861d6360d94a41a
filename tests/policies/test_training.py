"""`fleetcal train` as rsl-rl users expect it: TensorBoard logs without leading-slash tags,
native model_*.pt checkpoints, --resume, and a divergence guard that rolls back."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from fleetcal.cells.errors import ConfigError
from fleetcal.policies.policy_checkpoint import load_actor
from fleetcal.policies.training import check_train_config, load_train_config, train

pytestmark = pytest.mark.slow


def tiny(**training) -> dict:
    cfg = copy.deepcopy(load_train_config())
    cfg["runner"]["num_steps_per_env"] = 10
    cfg["runner"]["actor"]["hidden_dims"] = [16, 16]
    cfg["runner"]["critic"]["hidden_dims"] = [16, 16]
    cfg["training"].update(
        {"arms_per_cell": [1, 2], "iterations": 2, "guard_every": 1, "baseline_steps": 10}
    )
    cfg["training"].pop("imitation", None)  # the warm start has its own test
    cfg["training"].update(training)
    cfg["regimes"] = {"horizon": [8, 10], "validation_count": 5}
    return cfg


def test_logs_checkpoints_and_resume(tmp_path: Path) -> None:
    res = train(tiny(), log_dir=tmp_path / "run", log=lambda s: None)
    models = sorted(p.name for p in (tmp_path / "run").glob("model_*.pt"))
    assert "model_0.pt" in models and len(models) >= 2
    acc = EventAccumulator(str(tmp_path / "run"))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert "calibration/e_rms_mm" in tags and "Train/mean_reward" in tags
    assert not [t for t in tags if t.startswith("/")]
    _policy, meta = load_actor(res.checkpoint)
    assert meta["ppo_iterations"] == 2 and meta["collect_samples_per_s"] > 0
    assert res.collect_samples_per_s > 0 and res.update_samples_per_s > 0
    last = max((tmp_path / "run").glob("model_[0-9]*.pt"), key=lambda p: int(p.stem[6:]))
    res2 = train(tiny(), log_dir=tmp_path / "resumed", resume=last, log=lambda s: None)
    _policy, meta2 = load_actor(res2.checkpoint)
    assert meta2["resumed_from"] == str(last) and meta["resumed_from"] is None
    assert meta2["ppo_iterations"] == 2 and meta2["ppo_iterations_total"] == 4
    saved = torch.load(res2.log_dir / "model_good.pt", weights_only=False)
    before = torch.load(last, weights_only=False)
    assert saved["iter"] > before["iter"]
    # model_good.pt is numbered as model_k.pt: a resume from either goes on alike
    assert torch.load(tmp_path / "run" / "model_good.pt", weights_only=False)["iter"] == 1
    res3 = train(tiny(), log_dir=tmp_path / "from_good", resume=tmp_path / "run" / "model_good.pt",
                 log=lambda s: None)  # fmt: skip
    assert load_actor(res3.checkpoint)[1]["ppo_iterations_total"] == 4
    # The actor's normaliser stays frozen through a resumed run, as in the run it came from.
    for key in ("obs_normalizer._mean", "obs_normalizer._std", "obs_normalizer.count"):
        assert torch.equal(saved["actor_state_dict"][key], before["actor_state_dict"][key]), key
    with pytest.raises(ConfigError, match="not an rsl-rl model_"):
        train(tiny(), log_dir=tmp_path / "wrong", resume=res.checkpoint, log=lambda s: None)
    # Settings that change the networks' inputs must be the run's own.
    with pytest.raises(ConfigError, match="neighbours True -> False"):
        train(tiny(neighbours=False), log_dir=tmp_path / "other", resume=last, log=lambda s: None)
    # Another network, from a checkpoint away from its run's folder: refused, and the failed
    # run takes back the folder it made.
    loose = tmp_path / "loose" / last.name
    loose.parent.mkdir()
    loose.write_bytes(last.read_bytes())
    # The checkpoint carries its run's settings: moved away from its folder, still checked.
    with pytest.raises(ConfigError, match="neighbours True -> False"):
        train(tiny(neighbours=False), log_dir=tmp_path / "o2", resume=loose, log=lambda s: None)
    assert not (tmp_path / "o2").exists()
    small = tiny()
    small["runner"]["actor"]["hidden_dims"] = [8, 8]
    with pytest.raises(ConfigError, match="does not match this config's networks"):
        train(small, log_dir=tmp_path / "mismatch", resume=loose, log=lambda s: None)
    assert not (tmp_path / "mismatch").exists()


def test_divergence_guard_rolls_back_an_absurd_learning_rate(tmp_path: Path) -> None:
    cfg = tiny(iterations=3)
    cfg["runner"]["algorithm"].update({"learning_rate": 1.0e4, "schedule": "fixed"})
    lines: list[str] = []
    res = train(cfg, log_dir=tmp_path / "run", log=lines.append)
    assert res.rollbacks, lines
    assert any("divergence guard" in s and "rolled back" in s for s in lines)
    policy, _ = load_actor(res.checkpoint)
    out = policy(torch.zeros(4, policy.obs_mean.numel()))
    assert torch.isfinite(out).all()
    assert np.isfinite(res.history[-1]["learning_rate"])
    assert res.history[-1]["learning_rate"] < 1.0e4


def test_explore_only_moves_the_named_knob_and_keeps_the_rest_at_zero(tmp_path: Path) -> None:
    cfg = tiny(iterations=3, explore=["forget"])
    res = train(cfg, log_dir=tmp_path / "run", log=lambda s: None)
    policy, _ = load_actor(res.checkpoint)
    out = policy(torch.randn(256, policy.obs_mean.numel()))
    assert torch.all(out[:, [0, 1, 2, 4]] == 0.0)
    assert out[:, 3].abs().max() > 0.0  # PPO moved the forget output
    std = torch.load(tmp_path / "run" / "model_good.pt", weights_only=False)["actor_state_dict"][
        "distribution.log_std_param"
    ].exp()
    assert torch.all(std[[0, 1, 2, 4]] <= 1e-6) and std[3] > 0.05


def test_unknown_knob_is_a_config_error() -> None:
    with pytest.raises(ValueError, match=r"training\.explore: unknown knob"):
        check_train_config(tiny(explore=["forgett"]))


def test_a_spent_wall_budget_skips_the_warm_start_and_exports(tmp_path):
    """--max-wall-s is checked between phases too: a budget the baseline rollout already
    used up skips the imitation warm start instead of running it to its end."""
    cfg = tiny(
        max_wall_s=1e-3,
        imitation={"steps": 25, "horizon": 5, "epochs": 3, "forgets": [0.0, 0.15, 0.3]},
    )
    lines: list[str] = []
    res = train(cfg, iterations=5, log_dir=tmp_path / "run", log=lines.append)
    assert any("reached before the imitation warm start: skipped" in s for s in lines), lines
    assert not any(s.startswith("imitation:") for s in lines)
    assert res.imitation == {} and res.checkpoint.is_file()
