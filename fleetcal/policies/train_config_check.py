"""Checks of a training config before any world is built: every field `fleetcal train` reads,
so a typo or an out-of-range value is one line naming the field, not a traceback minutes in
(or, worse, a value silently ignored)."""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import inspect
from typing import Any

from fleetcal.cells.calibration_mdp import REWARD_KINDS, RewardConfig
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import ACTION_NAMES
from fleetcal.policies import forget_branching, forget_imitation
from fleetcal.policies.regimes import RegimeRanges

# training.<key>: (kind, minimum); kind "int" or "number" (minimum inclusive), "positive"
# (a number > 0), "bool"; sections and lists are checked on their own below.
SCALARS: dict[str, tuple[str, float | None]] = {
    "seed": ("int", 0),
    "iterations": ("int", 0),
    "max_wall_s": ("positive", None),
    "guard_every": ("int", 1),
    "collapse_drop": ("number", 0.0),
    "baseline_steps": ("int", 1),
    "episode_offset": ("int", 0),
    "neighbours": ("bool", None),
    "cell_critic": ("bool", None),
}
TRAINING_KEYS = {*SCALARS, "arms_per_cell", "estimator", "imitation", "branching", "explore"}
MAX_SEED = 2**32 - 1
RUNNER_SUPPLIED = {"self", "actor", "critic", "storage", "device", "multi_gpu_cfg"}


def check_train_config(cfg: dict[str, Any]) -> None:
    """Raise ValueError naming the field (e.g. `training.guard_every: expected an integer
    >= 1, got 0`) for anything `fleetcal train` would misread."""
    RegimeRanges.from_dict(cfg.get("regimes"))
    tr = cfg["training"]
    unknown = sorted(set(tr) - TRAINING_KEYS)
    if unknown:
        raise ValueError(f"training: unknown key(s) {unknown}; valid: {sorted(TRAINING_KEYS)}")
    for key, (kind, low) in SCALARS.items():
        if key in tr:
            _scalar(f"training.{key}", tr[key], kind, low)
    if "seed" in tr and tr["seed"] > MAX_SEED:
        raise ValueError(f"training.seed: expected at most {MAX_SEED}, got {tr['seed']!r}")
    arms = tr.get("arms_per_cell")
    if not isinstance(arms, list) or not arms or not all(_is_int(n) and n >= 1 for n in arms):
        raise ValueError(
            f"training.arms_per_cell: expected a non-empty list of integers >= 1, got {arms!r}"
        )
    estimator = str(tr.get("estimator", "ekf"))
    if estimator not in ESTIMATORS:
        raise ValueError(f"training.estimator: {estimator!r}, expected one of {tuple(ESTIMATORS)}")
    if tr.get("imitation") is not None:
        forget_imitation.ImitationConfig.from_dict(tr["imitation"])
    if tr.get("branching") is not None:
        forget_branching.BranchConfig.from_dict(tr["branching"])
    unknown = sorted(set(tr.get("explore") or []) - set(ACTION_NAMES))
    if unknown:
        raise ValueError(f"training.explore: unknown knob(s) {unknown}; expected {ACTION_NAMES}")
    _check_reward(cfg.get("reward"))
    _check_runner(cfg["runner"])


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _scalar(field: str, value: Any, kind: str, low: float | None) -> None:
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{field}: expected true or false, got {value!r}")
        return
    if kind == "positive":
        if not _is_number(value) or not value > 0:
            raise ValueError(f"{field}: expected a number > 0, got {value!r}")
        return
    ok = _is_int(value) if kind == "int" else _is_number(value)
    what = "an integer" if kind == "int" else "a number"
    if not ok or (low is not None and value < low):
        raise ValueError(f"{field}: expected {what} >= {low:g}, got {value!r}")


def _check_reward(reward: Any) -> None:
    if reward is None:
        return
    if not isinstance(reward, dict):
        raise ValueError(f"reward: expected a section, got {reward!r}")
    fields = {f.name: f.default for f in dataclasses.fields(RewardConfig)}
    unknown = sorted(set(reward) - set(fields))
    if unknown:
        raise ValueError(f"reward: unknown key(s) {unknown}; valid: {sorted(fields)}")
    kind = reward.get("kind", "multi_objective")
    if kind not in REWARD_KINDS:
        raise ValueError(f"reward.kind: {kind!r}, expected one of {REWARD_KINDS}")
    for key, value in reward.items():
        default = fields[key]
        if isinstance(default, bool):
            _scalar(f"reward.{key}", value, "bool", None)
        elif isinstance(default, float):
            _scalar(f"reward.{key}", value, "number", 0.0)


def _check_runner(runner: dict[str, Any]) -> None:
    _scalar("runner.num_steps_per_env", runner.get("num_steps_per_env"), "int", 1)
    algo = runner.get("algorithm")
    if not isinstance(algo, dict) or "class_name" not in algo:
        raise ValueError("runner.algorithm: expected a section with a class_name")
    lr = algo.get("learning_rate")
    if lr is not None:
        _scalar("runner.algorithm.learning_rate", lr, "positive", None)
    params = _init_parameters(str(algo["class_name"]))
    if params is not None:
        # rsl-rl passes the networks, storage, device and multi-GPU config itself, and takes
        # share_cnn_encoders out of the section before it calls the class
        params = (params - RUNNER_SUPPLIED) | {"share_cnn_encoders"}
        unknown = sorted(set(algo) - {"class_name"} - params)
        if unknown:
            near = difflib.get_close_matches(unknown[0], sorted(params), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ValueError(
                f"runner.algorithm: unknown key(s) {unknown} for {algo['class_name']}{hint}"
            )


def _init_parameters(class_name: str) -> set[str] | None:
    """Keyword parameters of `module:Class`'s constructor; None where it takes **kwargs or
    does not resolve (rsl-rl reports that itself)."""
    module, _, name = class_name.partition(":")
    try:
        cls = getattr(importlib.import_module(module), name)
        sig = inspect.signature(cls.__init__)
    except (ImportError, AttributeError, ValueError, TypeError):
        return None
    if any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
        return None
    return set(sig.parameters)
