"""A training config's every field is checked before any world is built: a value the
trainer would misread (or loop on) is one ValueError naming the field."""

from __future__ import annotations

import copy

import pytest

from fleetcal.cells.calibration_mdp import RewardConfig
from fleetcal.policies.train_config_check import check_train_config
from fleetcal.policies.training import load_train_config


def _with(section: str, **values) -> dict:
    cfg = copy.deepcopy(load_train_config())
    target = cfg
    for part in filter(None, section.split(".")):
        target = target.setdefault(part, {})
    target.update(values)
    return cfg


def test_the_shipped_config_passes() -> None:
    check_train_config(load_train_config())
    check_train_config(_with("runner.algorithm", share_cnn_encoders=False))  # rsl-rl's own key


@pytest.mark.parametrize(
    ("section", "values", "message"),
    [
        ("training", {"guard_every": 0}, "training.guard_every: expected an integer >= 1, got 0"),
        ("training", {"iterations": "ten"}, "training.iterations: expected an integer >= 0"),
        ("training", {"episode_offset": -5}, "training.episode_offset: expected an integer >= 0"),
        ("training", {"seed": 2**40}, "training.seed: expected at most"),
        ("training", {"max_wall_s": -1}, "training.max_wall_s: expected a number > 0"),
        ("training", {"neighbours": "yes"}, "training.neighbours: expected true or false"),
        ("training", {"arms_per_cell": []}, "training.arms_per_cell: expected a non-empty list"),
        ("training", {"arms_per_cell": [0]}, "training.arms_per_cell: expected a non-empty list"),
        ("training", {"iteration": 5}, "training: unknown key(s) ['iteration']"),
        ("reward", {"kind": "dense"}, "reward.kind: 'dense', expected one of"),
        ("reward", {"action_cots": 1.0}, "reward: unknown key(s) ['action_cots']"),
        ("reward", {"action_cost": -1.0}, "reward.action_cost: expected a number >= 0"),
        ("runner", {"num_steps_per_env": 0}, "runner.num_steps_per_env: expected an integer >= 1"),
        ("runner.algorithm", {"learning_rate": -1}, "runner.algorithm.learning_rate: expected"),
        ("runner.algorithm", {"clip_parm": 0.2}, "(did you mean 'clip_param'?)"),
        ("runner.algorithm", {"storage": None}, "unknown key(s) ['storage']"),
        ("regimes", {"p_fault": 3.0}, "regimes: p_fault is a probability, expected 0 to 1"),
        (
            "runner.actor",
            {"class_name": "nope.mod:Thing"},
            "runner.actor.class_name: cannot import 'nope.mod:Thing' (No module named 'nope')",
        ),
        ("runner.critic", {"class_name": "MLPModl"}, "runner.critic.class_name: cannot import"),
        ("runner.actor", {"hidden_dims": "64"}, "runner.actor.hidden_dims: expected a non-empty"),
        ("runner.critic", {"hidden_dims": [0]}, "runner.critic.hidden_dims: expected a non-empty"),
        ("runner.actor", {"hidden_dimz": [8]}, "(did you mean 'hidden_dims'?)"),
        ("runner.actor", {"obs_normalization": "yes"}, "runner.actor.obs_normalization: expected"),
        ("runner.actor.distribution_cfg", {"init_std": 0}, "init_std: expected a number > 0"),
        (
            "runner.algorithm",
            {"num_learning_epochs": 0},
            "runner.algorithm.num_learning_epochs: expected an integer >= 1, got 0",
        ),
        ("runner.algorithm", {"num_mini_batches": 0}, "num_mini_batches: expected an integer >= 1"),
        ("runner.algorithm", {"gamma": 5.0}, "runner.algorithm.gamma: expected a number in (0, 1]"),
        ("runner.algorithm", {"lam": 0}, "runner.algorithm.lam: expected a number in (0, 1]"),
        ("runner.algorithm", {"schedule": "adaptiv"}, "runner.algorithm.schedule: 'adaptiv'"),
        (
            "runner",
            {"num_steps_per_envv": 8},
            "runner: unknown key(s) ['num_steps_per_envv'] (did you mean 'num_steps_per_env'?)",
        ),
        ("", {"trainig": {}}, "unknown section(s) ['trainig'] (did you mean 'training'?)"),
        (
            "training.imitation",
            {"forgets": "0.1"},
            "training.imitation.forgets: expected a list of numbers, got '0.1'",
        ),
        ("training.imitation", {"steps": "5"}, "training.imitation.steps: expected an integer"),
        (
            "training.imitation",
            {"epochs": 0},
            "training.imitation.epochs: expected an integer >= 1",
        ),
        ("training.imitation", {"pool": 1}, "training.imitation.pool: expected true or false"),
    ],
)
def test_a_misread_value_names_its_field(section: str, values: dict, message: str) -> None:
    with pytest.raises(ValueError) as exc:
        check_train_config(_with(section, **values))
    assert message in str(exc.value)


def test_a_reward_kind_the_functions_do_not_know_is_refused() -> None:
    with pytest.raises(ValueError, match=r"reward\.kind: 'dense'"):
        RewardConfig(kind="dense")


def test_the_recurrent_actor_and_rsl_rl_short_names_pass() -> None:
    from fleetcal.policies.training import recurrent_actor

    cfg = _with("runner.critic", class_name="MLPModel")  # resolved inside rsl_rl, as it does
    cfg["runner"]["actor"] = recurrent_actor(cfg["runner"]["actor"])
    with pytest.raises(ValueError, match=r"runner\.actor: a recurrent actor \(--actor gru\)"):
        check_train_config(cfg)  # the shipped warm start fits a feed-forward actor only
    for key in ("imitation", "branching"):
        cfg["training"].pop(key, None)
    check_train_config(cfg)
    check_train_config(_with("runner.algorithm", gamma=1.0, lam=1))
