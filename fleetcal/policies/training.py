"""Train the EKF-steering policy with rsl-rl's own OnPolicyRunner (PPO) and ship the actor.

1. Baseline rollout. The actor's last layer is zero (steering_actor), so the initial policy is
   the default EKF. A zero-action rollout of the training regimes fixes the actor's input
   normaliser (then frozen): each feature's mean and std, except features that barely vary in
   training (std < MIN_STD: mask bits of always- or never-identifiable slots, a cap), which
   keep their raw scale (mean 0, std 1). A never-seen value of such a feature then moves the
   input by its own size, neither blanked (the old std 1e3) nor blown up (std ~ 0).
   With `training.imitation` the actor's "forget now" output is then fitted to paired
   constant-forget rollouts of the training regimes (forget_imitation.py): the shipped
   policy is that fit, with no PPO iterations after it. `--resume` skips both.
2. PPO with OnPolicyRunner.learn in chunks of `guard_every` iterations, each chunk ending in
   an rsl-rl native `model_<it>.pt` in log_dir (TensorBoard logs beside it). The divergence
   guard checks after every chunk: a NaN/Inf in the weights, an exception from the rollout
   (rsl-rl's NaN check), or a collapse of the mean episode return (below the median of the
   good chunks' by more than `collapse_drop`, or below the default EKF's baseline return
   until MIN_GOOD_CHUNKS are in; regimes differ, so single chunks are noisy)
   rolls the runner back to the last good checkpoint and halves the learning rate.
3. Export: the deterministic actor (normaliser + MLP) to a small weights-only file
   (policy_checkpoint), the shipped format.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from fleetcal.cells.calibration_mdp import RewardConfig
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import ACTION_NAMES
from fleetcal.cells.yaml_source import load_yaml
from fleetcal.policies import forget_branching, forget_imitation
from fleetcal.policies.policy_checkpoint import NumpyActor, git_commit, load_actor, save_actor
from fleetcal.policies.regimes import RegimeRanges, RegimeWorld
from fleetcal.policies.rsl_rl_adapter import CalibrationVecEnv
from fleetcal.policies.steering_actor import linear_layers
from fleetcal.policies.train_config_check import check_train_config
from fleetcal.policies.train_resume import (
    RUN_SETTINGS,
    check_resume_file,
    check_resume_settings,
    resume_from,
    run_settings,
    save_settings_inside,
    unmake_run_folder,
)

HERE = Path(__file__).resolve().parent
DEFAULT_CONFIG = HERE / "train_config.yaml"
SEED_STRIDE = 10_000_000  # episode numbers per training seed
MIN_STD = 0.05
# Chunks see different random regimes: one chunk's mean return is no reference (a single
# hard draw once rolled back a healthy run), the median of a few is.
MIN_GOOD_CHUNKS = 3

Log = Callable[[str], None]


def load_train_config(path: str | Path | None = None) -> dict[str, Any]:
    """The training config; a file that is not one (a scenario, YAML that does not parse) is
    a ConfigError naming it."""
    src = Path(path or DEFAULT_CONFIG)
    cfg = load_yaml(src).data
    shipped = "fleetcal/policies/train_config.yaml"
    if not isinstance(cfg, dict):
        why = f"not a training config (expected sections 'runner' and 'training', as in {shipped})"
        raise ConfigError(src, "", why)
    for key in ("runner", "training"):
        if not isinstance(cfg.get(key), dict):
            why = f"missing or not a section (not a training config; see {shipped})"
            raise ConfigError(src, key, why)
    return cfg


@dataclass
class TrainResult:
    checkpoint: Path
    log_dir: Path
    wall_s: float
    iterations: int
    history: list[dict[str, float]] = field(default_factory=list)
    rollbacks: list[dict[str, float]] = field(default_factory=list)
    baseline_return: float = float("nan")
    collect_samples_per_s: float = float("nan")
    update_samples_per_s: float = float("nan")
    imitation: dict[str, Any] = field(default_factory=dict)
    branching: dict[str, float] = field(default_factory=dict)

    @property
    def final_reward(self) -> float:
        tail = [h["return"] for h in self.history[-3:] if np.isfinite(h["return"])]
        return float(np.mean(tail)) if tail else float("nan")


def recurrent_actor(actor_cfg: dict[str, Any], hidden: int = 64) -> dict[str, Any]:
    """The recurrent variant of an actor config: a GRU of `hidden` units in front of one MLP
    layer of the same width, same activation, normaliser and distribution."""
    out = copy.deepcopy(actor_cfg)
    out.update(
        class_name="fleetcal.policies.steering_actor:SteeringRNNModel",
        rnn_type="gru",
        rnn_hidden_dim=hidden,
        rnn_num_layers=1,
        hidden_dims=[hidden],
    )
    return out


def fixed_normaliser(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and std for the actor input (see module docstring)."""
    mean, std = obs.mean(0), obs.std(0)
    flat = std < MIN_STD
    return torch.where(flat, 0.0, mean), torch.where(flat, 1.0, std)


def freeze_normaliser(model: Any, mean: torch.Tensor, std: torch.Tensor) -> None:
    """Write fixed statistics into rsl-rl's EmpiricalNormalization and stop it updating."""
    norm = model.obs_normalizer
    norm._mean.copy_(mean.unsqueeze(0))
    norm._std.copy_(std.unsqueeze(0))
    norm._var.copy_((std**2).unsqueeze(0))
    norm.count.fill_(1)
    norm.until = 0  # EmpiricalNormalization.update returns once count >= until


def save_kept(runner: OnPolicyRunner, path: Path) -> None:
    """model_good.pt, numbered as rsl-rl numbers its model_k.pt (by the last iteration done,
    one below the count), so that --resume from either goes on at the same iteration."""
    runner.current_learning_iteration -= 1
    try:
        runner.save(str(path))
    finally:
        runner.current_learning_iteration += 1


def baseline_rollout(env: CalibrationVecEnv, steps: int) -> tuple[torch.Tensor, float]:
    """Zero-action (default EKF) rollout: policy observations (T * R, obs) and mean return."""
    obs = [env.get_observations()["policy"]]
    zero = torch.zeros(env.num_envs, env.num_actions)
    for _ in range(steps):
        obs.append(env.step(zero)[0]["policy"])
    fin = env.pop_finished()
    ret = float(np.mean([f["return"] for f in fin])) if fin else float("nan")
    return torch.cat(obs), ret


def _weights_finite(runner: OnPolicyRunner) -> bool:
    return all(
        bool(torch.isfinite(p).all())
        for m in (runner.alg.actor, runner.alg.critic)
        for p in m.parameters()
    )


def _set_lr(runner: OnPolicyRunner, lr: float) -> None:
    runner.alg.learning_rate = lr
    for g in runner.alg.optimizer.param_groups:
        g["lr"] = lr


def make_env(cfg: dict[str, Any], seed: int) -> CalibrationVecEnv:
    tr = cfg["training"]
    arms = [int(n) for n in tr["arms_per_cell"]]
    reward = RewardConfig(**cfg.get("reward", {}))
    world = RegimeWorld(arms, RegimeRanges.from_dict(cfg.get("regimes")))
    return CalibrationVecEnv(
        world,
        arms,
        episode_offset=int(tr["episode_offset"]) + seed * SEED_STRIDE,
        neighbours=bool(tr.get("neighbours", True)),
        cell_critic=bool(tr.get("cell_critic", True)),
        reward=reward,
        estimator=str(tr.get("estimator", "ekf")),
        max_episode_length=int(RegimeRanges.from_dict(cfg.get("regimes")).horizon[1]),
    )


FROZEN_STD = 1e-6  # rsl-rl's smallest std: a frozen knob's samples are its mean, 0


def explore_only(runner: OnPolicyRunner, knobs: list[str]) -> None:
    """Let PPO move only these knobs: every other action column keeps mean 0 (its last-layer
    row and bias get no gradient) and std FROZEN_STD, so its exploration costs nothing and its
    likelihood ratio is 1."""
    actor = runner.alg.actor
    n = int(runner.env.num_actions)
    names = ACTION_NAMES[:n]
    unknown = sorted(set(knobs) - set(names))
    if unknown:
        raise ValueError(f"training.explore: unknown knob(s) {unknown}; expected {names}")
    frozen = torch.tensor([k not in knobs for k in names])
    last = linear_layers(actor.mlp)[-1]
    dist = actor.distribution
    with torch.no_grad():
        last.weight[frozen] = 0.0
        last.bias[frozen] = 0.0
        dist.log_std_param[frozen] = float(np.log(FROZEN_STD))
    keep = (~frozen).to(torch.float32)
    last.weight.register_hook(lambda g: g * keep[:, None])
    last.bias.register_hook(lambda g: g * keep)
    dist.log_std_param.register_hook(lambda g: g * keep)


def make_env_cells(cfg: dict[str, Any], seed: int, shift: int) -> SteeredCells:
    """SteeredCells of `make_env(cfg, seed)` whose episode numbers start `shift` later."""
    shifted = copy.deepcopy(cfg)
    shifted["training"]["episode_offset"] = int(cfg["training"]["episode_offset"]) + shift
    return make_env(shifted, seed).cells


def warm_start(runner: OnPolicyRunner, cfg: dict[str, Any], seed: int, log: Log) -> dict[str, Any]:
    """Fit the actor's forget (and window) output to paired constant-action rollouts
    (forget_imitation)."""
    im = forget_imitation.ImitationConfig.from_dict(cfg["training"]["imitation"])
    estimator = str(cfg["training"].get("estimator", "ekf"))
    base = ESTIMATORS[estimator][0].forget
    t0 = time.perf_counter()
    data = forget_imitation.collect(
        functools.partial(make_env_cells, cfg, seed, SEED_STRIDE // 2),
        im,
        base,
        int(runner.env.num_actions),
    )
    summary = data.summary()
    log(
        f"imitation: {len(data.labels())} paired rollouts of {im.steps} steps in "
        f"{time.perf_counter() - t0:.0f} s; mean cost of each constant action against the "
        "base: " + ", ".join(f"{k} {v:.4f}" for k, v in summary.items())
    )
    stats: dict[str, Any] = forget_imitation.fit_actor(runner.alg.actor, data, im, base, seed, log)
    stats["rollouts"] = summary
    return stats


def branch_refit(
    runner: OnPolicyRunner, cfg: dict[str, Any], seed: int, log: Log, log_path: Path
) -> dict[str, float]:
    """One policy-iteration step on the forget (forget_branching): Q of the actor as it is,
    on the worlds of the constant-forget rollouts, then the actor refitted to it."""
    tr = cfg["training"]
    bc = forget_branching.BranchConfig.from_dict(tr["branching"])
    im = forget_imitation.ImitationConfig.from_dict(tr.get("imitation"))
    im = dataclasses.replace(im, action_cost=bc.action_cost)
    base = ESTIMATORS[str(tr.get("estimator", "ekf"))][0].forget
    actor_cfg = cfg["runner"]["actor"]
    meta = {"hidden_dims": actor_cfg["hidden_dims"], "activation": actor_cfg["activation"]}
    path = save_actor(runner.alg.get_policy(), log_path / "before_branching.pt", meta)
    numpy_actor = NumpyActor(load_actor(path)[0], str(actor_cfg["activation"]))

    def policy(obs: np.ndarray) -> np.ndarray:
        return numpy_actor(obs).astype(float)

    t0 = time.perf_counter()
    cells = make_env_cells(cfg, seed, SEED_STRIDE // 2)
    data = forget_branching.collect_branched(cells, policy, bc, base, log)
    log(
        f"branching: {len(data.obs)} samples in {time.perf_counter() - t0:.0f} s; mean cost "
        "of each first forget against the base: "
        + ", ".join(f"{k} {v:.4f}" for k, v in data.summary().items())
    )
    return forget_imitation.fit_actor(runner.alg.actor, data, im, base, seed, log)


def run_paths(log_dir: str | Path | None, out: str | Path | None, stamp: str) -> tuple[Path, Path]:
    """The run's log folder (default runs/train/<stamp>) and exported policy (default in
    it): a second run never overwrites the first one's."""
    log_path = Path(log_dir) if log_dir else Path("runs") / "train" / stamp
    return log_path, Path(out) if out else log_path / "calibration_policy.pt"


def train(
    config: str | Path | dict[str, Any] | None = None,
    iterations: int | None = None,
    out: str | Path | None = None,
    log_dir: str | Path | None = None,
    seed: int = 0,
    resume: str | Path | None = None,
    log: Log = print,
    threads: int = 1,
) -> TrainResult:
    """Train per the config (module docstring); export the actor to `out`
    (default: <log_dir>/calibration_policy.pt)."""
    t_start = time.perf_counter()
    commit = git_commit()
    cfg = copy.deepcopy(config if isinstance(config, dict) else load_train_config(config))
    tr = cfg["training"]
    iterations = int(tr["iterations"] if iterations is None else iterations)
    check_train_config(cfg, resuming=bool(resume))
    log_path, out_path = run_paths(log_dir, out, time.strftime("%Y%m%d-%H%M%S"))
    if resume:
        check_resume_file(Path(resume))
        check_resume_settings(Path(resume), cfg)
    made = not log_path.exists()
    log_path.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    np.random.seed(seed)
    # One intra-op thread: the nets are tiny, and on a shared 2-core machine two threads made
    # each PPO minibatch ~35x slower (3.7 ms vs 134 ms measured under load).
    torch.set_num_threads(threads)
    env = make_env(cfg, seed)
    runner = OnPolicyRunner(env, copy.deepcopy(cfg["runner"]), log_dir=str(log_path), device="cpu")
    save_settings_inside(runner, run_settings(cfg))
    update_s = [0.0]
    raw_update = runner.alg.update

    def timed_update(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        res = raw_update(*a, **k)
        update_s[0] += time.perf_counter() - t0
        return res

    runner.alg.update = timed_update  # type: ignore[method-assign]
    result = TrainResult(out_path, log_path, 0.0, iterations)
    max_wall = float(tr.get("max_wall_s", float("inf")))
    if max_wall < float("inf"):  # said up front: a long --iterations may not fit in it
        log(f"budget: {max_wall:.0f} s of wall clock (max_wall_s; --max-wall-s), then export")

    def spent(phase: str) -> bool:
        """The wall budget is checked between phases (one begun runs to its end)."""
        if time.perf_counter() - t_start <= max_wall:
            return False
        log(f"wall-clock budget of {max_wall:.0f} s reached before {phase}: skipped")
        return True

    if resume:
        try:
            resume_from(runner, Path(resume))
        except ConfigError:  # another network: the folder this run made goes with it
            unmake_run_folder(log_path, made)
            raise
        log(f"resumed from {resume} at iteration {runner.current_learning_iteration}")
    # written once the run can go on: a refused resume keeps the folder's own file
    (log_path / RUN_SETTINGS).write_text(json.dumps(run_settings(cfg), indent=1))
    if not resume:
        obs, result.baseline_return = baseline_rollout(env, int(tr.get("baseline_steps", 40)))
        freeze_normaliser(runner.alg.actor, *fixed_normaliser(obs))
        log(
            f"baseline ({tr.get('estimator', 'ekf')} with its default forget, zero action): "
            f"{len(obs)} samples, mean episode return "
            f"{result.baseline_return:.3f}"
        )
        if tr.get("imitation") is not None and not spent("the imitation warm start"):
            result.imitation = warm_start(runner, cfg, seed, log)
        if tr.get("branching") is not None and not spent("the branching refit"):
            result.branching = branch_refit(runner, cfg, seed, log, log_path)
    if tr.get("explore"):
        explore_only(runner, list(tr["explore"]))
    every = int(tr.get("guard_every", 10))
    drop = float(tr.get("collapse_drop", 0.5))
    good = log_path / "model_good.pt"
    save_kept(runner, good)
    good_returns: list[float] = []
    samples_per_it = int(cfg["runner"]["num_steps_per_env"]) * env.num_envs
    t_collect0, steps0 = time.perf_counter(), env.agent_steps
    done_its = 0
    while done_its < iterations:
        if time.perf_counter() - t_start > max_wall:
            log(f"wall-clock budget of {max_wall:.0f} s reached after {done_its} iterations")
            break
        n = min(every, iterations - done_its)
        t0, u0 = time.perf_counter(), update_s[0]
        error = ""
        try:
            runner.learn(n)
        except (ValueError, RuntimeError) as exc:
            error = str(exc).splitlines()[0][:120]
        runner.current_learning_iteration += 1
        done_its += n
        fin = env.pop_finished()
        ret = float(np.mean([f["return"] for f in fin])) if fin else float("nan")
        e_fin = float(np.mean([f["e_final_mm"] for f in fin])) if fin else float("nan")
        wall = time.perf_counter() - t0
        upd = update_s[0] - u0
        row = {
            "iteration": float(runner.current_learning_iteration),
            "return": ret,
            "final_e_rms_mm": e_fin,
            "episodes": float(len(fin)),
            "seconds": wall,
            "collect_samples_per_s": n * samples_per_it / max(wall - upd, 1e-9),
            "update_samples_per_s": n * samples_per_it / max(upd, 1e-9),
            "learning_rate": float(runner.alg.learning_rate),
        }
        enough = len(good_returns) >= MIN_GOOD_CHUNKS
        ref = float(np.median(good_returns)) if enough else result.baseline_return
        collapsed = np.isfinite(ret) and np.isfinite(ref) and ret < ref - drop
        if error or not _weights_finite(runner) or (not np.isfinite(ret) and fin) or collapsed:
            why = error or ("non-finite weights" if not _weights_finite(runner) else "collapse")
            it = runner.current_learning_iteration
            runner.load(str(good))
            runner.current_learning_iteration = it
            _set_lr(runner, float(runner.alg.learning_rate) * 0.5)
            result.rollbacks.append({"iteration": float(it), "return": ret, "reference": ref})
            log(
                f"divergence guard: {why} at iteration {it} (return {ret:.3f}, reference "
                f"{ref:.3f}); rolled back to {good.name}, learning rate now "
                f"{runner.alg.learning_rate:.1e}"
            )
        else:
            if np.isfinite(ret):
                good_returns.append(ret)
            save_kept(runner, good)
        row["learning_rate"] = float(runner.alg.learning_rate)
        result.history.append(row)
        log(
            f"ppo {done_its}/{iterations} ({runner.current_learning_iteration} in all; kept: "
            f"{good.name}): "
            + (
                f"return {ret:.3f}, final E_rms {e_fin:.3f} mm, {len(fin)} episodes, "
                if fin
                else "no episode ended in these iterations (episodes are longer), "
            )
            + "collect "
            f"{row['collect_samples_per_s']:.0f} samples/s, update "
            f"{row['update_samples_per_s']:.0f} samples/s, lr {row['learning_rate']:.1e}"
        )
    total = time.perf_counter() - t_collect0
    result.collect_samples_per_s = (env.agent_steps - steps0) / max(total - update_s[0], 1e-9)
    result.update_samples_per_s = (env.agent_steps - steps0) / max(update_s[0], 1e-9)
    result.wall_s = time.perf_counter() - t_start
    result.iterations = done_its
    meta = _metadata(cfg, seed, env, result, commit)
    # a resumed run's own iterations above; where it started, and the total, here
    meta["resumed_from"] = str(resume) if resume else None
    meta["ppo_iterations_total"] = int(runner.current_learning_iteration)
    try:
        save_actor(runner.alg.get_policy(), out_path, meta)
    except OSError as exc:  # the folder went away or became read-only while training
        kept = save_actor(runner.alg.get_policy(), log_path / f"unsaved-{out_path.name}", meta)
        why = f"cannot write it ({exc.strerror or exc}); the trained policy is kept in {kept}"
        raise ConfigError(out_path, "--out", why) from None
    log(
        f"trained {done_its} iterations in {result.wall_s:.0f} s: collection "
        f"{result.collect_samples_per_s:.0f} samples/s, update "
        f"{result.update_samples_per_s:.0f} samples/s, {len(result.rollbacks)} rollback(s)"
    )
    log(f"saved {out_path} ({out_path.stat().st_size / 1024:.0f} KiB); logs in {log_path}")
    return result


def _metadata(
    cfg: dict[str, Any], seed: int, env: CalibrationVecEnv, res: TrainResult, commit: str
) -> dict[str, Any]:
    actor_cfg = cfg["runner"]["actor"]
    return {
        "actor_class": str(actor_cfg["class_name"]),
        "hidden_dims": [int(h) for h in actor_cfg["hidden_dims"]],
        "activation": str(actor_cfg["activation"]),
        "git_commit": commit,
        "rsl_rl_version": version("rsl-rl-lib"),
        "seed": int(seed),
        "arms_per_cell": env.cfg["arms_per_cell"],
        "neighbours": env.cfg["neighbours"],
        "cell_critic": env.cfg["cell_critic"],
        "estimator": env.cfg["estimator"],
        "ppo_iterations": int(res.iterations),
        "agent_steps": int(env.agent_steps),
        "train_wall_s": float(res.wall_s),
        "collect_samples_per_s": float(res.collect_samples_per_s),
        "update_samples_per_s": float(res.update_samples_per_s),
        "baseline_return": float(res.baseline_return),
        "final_reward": float(res.final_reward),
        "rollbacks": len(res.rollbacks),
        "imitation": res.imitation,
        "branching": res.branching,
        "history": res.history,
        "config": cfg,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
