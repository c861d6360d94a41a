"""Checks of a training config before any world is built: every field `fleetcal train` reads,
so a typo or an out-of-range value is one line naming the field, not a traceback minutes in
(or, worse, a value silently ignored)."""

from __future__ import annotations

import dataclasses
import difflib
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
#: what a network's constructor gets from rsl-rl, not from its config section
MODEL_SUPPLIED = {"self", "obs", "obs_groups", "obs_set", "output_dim", "cnns"}
#: the keys rsl-rl's OnPolicyRunner (5.x) and its logger read; any other is a typo
RUNNER_KEYS = {
    "num_steps_per_env",
    "save_interval",
    "check_for_nan",
    "obs_groups",
    "algorithm",
    "actor",
    "critic",
    "logger",
    "wandb_project",
    "neptune_project",
    "run_name",
    "torch_compile_mode",
}
#: the sections of a training config
SECTIONS = {"runner", "training", "reward", "regimes"}


def check_train_config(cfg: dict[str, Any], resuming: bool = False) -> None:
    """Raise ValueError naming the field (e.g. `training.guard_every: expected an integer
    >= 1, got 0`) for anything `fleetcal train` would misread; `resuming`: the warm start is
    skipped, so a recurrent actor may keep a config that has one."""
    unknown = sorted(set(cfg) - SECTIONS)
    if unknown:
        raise ValueError(f"unknown section(s) {unknown}{_near(unknown[0], SECTIONS)}")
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
    warm_start = [k for k in ("imitation", "branching") if tr.get(k) is not None]
    if warm_start and not resuming and cfg.get("runner", {}).get("actor", {}).get("rnn_type"):
        raise ValueError(
            "runner.actor: a recurrent actor (--actor gru) cannot take the warm start, which "
            "fits a feed-forward actor to single observations: add --no-warm-start (or remove "
            f"training.{warm_start[0]} from a copy of the config), for PPO from the start"
        )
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
    unknown = sorted(set(runner) - RUNNER_KEYS)
    if unknown:
        raise ValueError(f"runner: unknown key(s) {unknown}{_near(unknown[0], RUNNER_KEYS)}")
    _scalar("runner.num_steps_per_env", runner.get("num_steps_per_env"), "int", 1)
    if "save_interval" in runner:
        _scalar("runner.save_interval", runner["save_interval"], "int", 1)
    if "check_for_nan" in runner:
        _scalar("runner.check_for_nan", runner["check_for_nan"], "bool", None)
    algo = _section(runner, "algorithm", RUNNER_SUPPLIED, extra={"share_cnn_encoders"})
    for key in ("num_learning_epochs", "num_mini_batches"):
        if key in algo:
            _scalar(f"runner.algorithm.{key}", algo[key], "int", 1)
    for key in ("gamma", "lam"):
        if key in algo and not (_is_number(algo[key]) and 0 < algo[key] <= 1):
            raise ValueError(
                f"runner.algorithm.{key}: expected a number in (0, 1], got {algo[key]!r}"
            )
    for key in ("learning_rate", "clip_param", "max_grad_norm"):
        if key in algo:
            _scalar(f"runner.algorithm.{key}", algo[key], "positive", None)
    for key in ("value_loss_coef", "entropy_coef"):
        if key in algo:
            _scalar(f"runner.algorithm.{key}", algo[key], "number", 0.0)
    if algo.get("schedule", "fixed") not in ("adaptive", "fixed"):
        raise ValueError(
            f"runner.algorithm.schedule: {algo['schedule']!r}, expected 'adaptive' or 'fixed'"
        )
    for net in ("actor", "critic"):
        _check_network(runner, net)


def _check_network(runner: dict[str, Any], net: str) -> None:
    """`runner.actor` / `runner.critic`: a class rsl-rl can build and the values it takes."""
    sec = _section(runner, net, MODEL_SUPPLIED)
    dims = sec.get("hidden_dims")
    if "hidden_dims" in sec and (
        not isinstance(dims, list) or not dims or not all(_is_int(d) and d >= 1 for d in dims)
    ):
        raise ValueError(
            f"runner.{net}.hidden_dims: expected a non-empty list of integers >= 1, got {dims!r}"
        )
    if "activation" in sec and not isinstance(sec["activation"], str):
        raise ValueError(
            f"runner.{net}.activation: expected a name such as elu, got {sec['activation']!r}"
        )
    if "obs_normalization" in sec:
        _scalar(f"runner.{net}.obs_normalization", sec["obs_normalization"], "bool", None)
    if sec.get("distribution_cfg") is not None:
        dist = _section(sec, "distribution_cfg", {"self", "output_dim"}, f"runner.{net}")
        if "init_std" in dist:
            _scalar(f"runner.{net}.distribution_cfg.init_std", dist["init_std"], "positive", None)


def _section(
    parent: dict[str, Any],
    key: str,
    supplied: set[str],
    where: str = "runner",
    extra: frozenset[str] = frozenset(),
) -> dict[str, Any]:
    """`parent[key]`: a section whose class_name resolves as rsl-rl resolves it, with only
    keys that class's constructor takes (where it names them)."""
    field = f"{where}.{key}"
    sec = parent.get(key)
    if not isinstance(sec, dict) or "class_name" not in sec:
        raise ValueError(f"{field}: expected a section with a class_name, got {sec!r}")
    name = sec["class_name"]
    cls = _resolve(f"{field}.class_name", name)
    params = _init_parameters(cls)
    if params is not None:
        params = (params - supplied) | set(extra)
        unknown = sorted(set(sec) - {"class_name"} - params)
        if unknown:
            raise ValueError(
                f"{field}: unknown key(s) {unknown} for {name}{_near(unknown[0], params)}"
            )
    return sec


def _near(word: str, choices: set[str]) -> str:
    near = difflib.get_close_matches(word, sorted(choices), n=1)
    return f" (did you mean {near[0]!r}?)" if near else f"; valid: {sorted(choices)}"


def _resolve(field: str, name: Any) -> type:
    """The class rsl-rl would build (``module:Class``, ``module.Class`` or an rsl-rl name)."""
    from rsl_rl.utils.utils import resolve_callable

    if not isinstance(name, str) or not name:
        raise ValueError(f"{field}: expected 'module:Class', got {name!r}")
    try:
        cls = resolve_callable(name)
    except (ImportError, AttributeError, ValueError, TypeError) as exc:
        why = " ".join(str(exc).split())[:160]
        raise ValueError(f"{field}: cannot import {name!r} ({why})") from None
    if not inspect.isclass(cls):
        raise ValueError(f"{field}: {name!r} is not a class")
    return cls


def _init_parameters(cls: type) -> set[str] | None:
    """Keyword parameters of a class's constructor, through subclasses that pass **kwargs on
    to their base; None where the chain ends in **kwargs (nothing to check against)."""
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        try:
            sig = inspect.signature(init)
        except (ValueError, TypeError):
            return None
        names |= {
            n for n, p in sig.parameters.items() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
        }
        if not any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values()):
            return names
    return None
