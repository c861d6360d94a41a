"""Train the RL calibration policy with rsl-rl's own OnPolicyRunner (PPO) and ship the actor.

Two phases, both on the same `CalibrationVecEnv` rows:

1. Warm start from the iterative-Jacobian teacher. The observation holds each slot's damped
   Gauss-Newton step in trust-region units, so that update is the action
   a* = clip(g * step, -1, 1) on the identifiable slots. Rollouts of the teacher (with a little
   action noise so off-path states are covered) fix the actor's observation normaliser and
   fit the critic to the teacher's discounted returns. A plain MLP actor is behaviour-cloned
   onto a* (`clone_actor: true`); the shipped GainMLPModel actor (gain_actor.py) equals the
   teacher by construction at initialisation, so it is not cloned. PPO then starts from a
   policy as good as the baseline and a critic that already ranks states, instead of from a
   random policy that would wreck every calibration it touches.
2. PPO fine-tuning with OnPolicyRunner.learn, one runner iteration at a time so progress
   (episode return, final E_rms of the training episodes) is logged as it goes.

The actor's normaliser is set from the warm-start data and frozen: per-slot scales from the
slots' RMS on arms where they are identifiable, mask bits and globals left as the MDP scales
them, except globals that never varied in training (e.g. the neighbour clearance, at its cap
when the training arms stand far apart): those are scaled to ~0. A learnt running normaliser
would map a never-seen global (a payload on an arm trained unloaded, a neighbour closer than in
training) many sigmas away; this one cannot.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.policies.policy_checkpoint import git_commit, save_actor, shipped_checkpoint
from fleetcal.policies.rsl_rl_adapter import CalibrationVecEnv

HERE = Path(__file__).resolve().parent
DEFAULT_CONFIG = HERE / "train_config.yaml"
DEFAULT_SCENARIO = HERE / "train_scenario.yaml"
STEP_SCALE_FLOOR = 0.25  # x median slot scale, for slots rarely or never identifiable
SEED_STRIDE = 100_000  # episode numbers per training seed
CONSTANT_FEATURE_STD = 0.01  # a global this steady in training taught the policy nothing
NEUTRALISED_STD = 1e3  # ... so it is scaled to ~0 and an unseen value cannot steer the net

Log = Callable[[str], None]


def load_train_config(path: str | Path | None = None) -> dict[str, Any]:
    with open(path or DEFAULT_CONFIG) as f:
        cfg = yaml.safe_load(f)
    for key in ("runner", "pretrain", "training"):
        if key not in cfg:
            raise ValueError(f"{path or DEFAULT_CONFIG}: missing section '{key}'")
    return cfg


@dataclass
class TrainResult:
    checkpoint: Path
    wall_s: float
    iterations: int
    pretrain: dict[str, float]
    history: list[dict[str, float]] = field(default_factory=list)

    @property
    def final_reward(self) -> float:
        """Mean episode return over the last (up to) 10 PPO iterations."""
        tail = [h["return"] for h in self.history[-10:] if np.isfinite(h["return"])]
        return float(np.mean(tail)) if tail else float("nan")


def teacher_actions(obs: torch.Tensor, gain: float) -> torch.Tensor:
    """The iterative-Jacobian step as an action: clip(gain * GN step / trust) on masked slots."""
    step, mask = obs[:, :P_MAX], obs[:, 2 * P_MAX : 3 * P_MAX]
    return torch.clamp(gain * step * mask, -1.0, 1.0)


def collect_teacher(
    env: CalibrationVecEnv, steps: int, gain: float, noise_std: float, gen: torch.Generator
) -> dict[str, Any]:
    """Roll the teacher for `steps` env steps with noise of `noise_std` x |GN step| per slot
    (a jittered gain, as the actor explores); stores obs, targets, rewards, dones."""
    obs = env.get_observations()
    seq: dict[str, list] = {"obs": [], "target": [], "reward": [], "done": []}
    for _ in range(steps):
        target = teacher_actions(obs["policy"], gain)
        step = obs["policy"][:, :P_MAX] * obs["policy"][:, 2 * P_MAX : 3 * P_MAX]
        noise = noise_std * torch.randn(target.shape, generator=gen) * step.abs()
        nxt, rew, done, _ = env.step(target + noise)
        seq["obs"].append(obs)
        seq["target"].append(target)
        seq["reward"].append(rew)
        seq["done"].append(done)
        obs = nxt
    return {
        "obs": torch.stack(seq["obs"]),  # TensorDict (T, E)
        "target": torch.stack(seq["target"]),
        "reward": torch.stack(seq["reward"]),
        "done": torch.stack(seq["done"]).bool(),
    }


def discounted_returns(reward: torch.Tensor, done: torch.Tensor, gamma: float) -> torch.Tensor:
    """Monte-Carlo returns (T, E) that restart at every episode end."""
    ret = torch.zeros_like(reward)
    acc = torch.zeros(reward.shape[1])
    for t in reversed(range(reward.shape[0])):
        acc = reward[t] + gamma * acc * (~done[t]).float()
        ret[t] = acc
    return ret


def fixed_normaliser(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and scale for the actor input (see module docstring)."""
    dim = obs.shape[1]
    mean, std = torch.zeros(dim), torch.ones(dim)
    mask = obs[:, 2 * P_MAX : 3 * P_MAX] > 0.5
    for block in (0, P_MAX):
        x = obs[:, block : block + P_MAX]
        n = mask.sum(0)
        rms = torch.sqrt((x**2 * mask).sum(0) / n.clamp(min=1))
        seen = n > 0
        med = rms[seen].median() if seen.any() else torch.tensor(1.0)
        rms = torch.where(seen, rms, med).clamp(min=float(STEP_SCALE_FLOOR * med))
        std[block : block + P_MAX] = rms
    glob = obs[:, 3 * P_MAX :]
    flat = glob.std(0) < CONSTANT_FEATURE_STD
    mean[3 * P_MAX :] = torch.where(flat, glob.mean(0), 0.0)
    std[3 * P_MAX :] = torch.where(flat, NEUTRALISED_STD, 1.0)
    return mean, std


def freeze_normaliser(actor: Any, mean: torch.Tensor, std: torch.Tensor) -> None:
    """Write fixed statistics into rsl-rl's EmpiricalNormalization and stop it updating."""
    norm = actor.obs_normalizer
    norm._mean.copy_(mean.unsqueeze(0))
    norm._std.copy_(std.unsqueeze(0))
    norm._var.copy_((std**2).unsqueeze(0))
    norm.count.fill_(1)
    norm.until = 0  # EmpiricalNormalization.update returns once count >= until


def base_std(actor: Any) -> float:
    """The distribution's learnt std (relative to |GN step| for the gain actor's noise)."""
    dist = actor.distribution
    if hasattr(dist, "log_std_param"):
        return float(dist.log_std_param.detach().exp().mean())
    return float(dist.std_param.detach().mean())


def pretrain(
    runner: OnPolicyRunner, env: CalibrationVecEnv, cfg: dict[str, Any], gamma: float, log: Log
) -> dict[str, float]:
    """Behaviour-clone the actor onto the teacher and fit the critic to its returns."""
    gen = torch.Generator().manual_seed(int(cfg.get("seed", 0)))
    steps = int(cfg["episodes_per_cell"]) * env.max_episode_length
    t0 = time.perf_counter()
    data = collect_teacher(
        env, steps, float(cfg["teacher_gain"]), float(cfg["exploration_std"]), gen
    )
    collect_s = time.perf_counter() - t0
    obs: TensorDict = data["obs"].reshape(-1)
    target = data["target"].reshape(-1, P_MAX)
    returns = discounted_returns(data["reward"], data["done"], gamma).reshape(-1, 1)
    actor, critic = runner.alg.actor, runner.alg.critic
    freeze_normaliser(actor, *fixed_normaliser(obs["policy"]))
    critic.train()
    critic.update_normalization(obs)
    clone = bool(cfg.get("clone_actor", True))
    params = (list(actor.mlp.parameters()) if clone else []) + list(critic.parameters())
    opt = torch.optim.Adam(params, lr=float(cfg["learning_rate"]))
    n, bs = len(target), int(cfg["batch_size"])
    scale = float(target.pow(2).mean().clamp(min=1e-12))
    vscale = float(returns.var().clamp(min=1e-12))
    for _ in range(int(cfg["epochs"])):
        for idx in torch.randperm(n, generator=gen).split(bs):
            loss = (critic(obs[idx]) - returns[idx]).pow(2).mean() / vscale
            if clone:
                loss = loss + (actor(obs[idx]) - target[idx]).pow(2).mean() / scale
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        a_res = float((actor(obs) - target).pow(2).mean() / scale)
        v_res = float((critic(obs) - returns).pow(2).mean() / vscale)
    fin = [f["e_final_mm"] for f in env.pop_finished()]
    stats = {
        "samples": float(n),
        "collect_s": collect_s,
        "train_s": time.perf_counter() - t0 - collect_s,
        "actor_r2": 1.0 - a_res,
        "critic_r2": 1.0 - v_res,
        "teacher_final_e_rms_mm": float(np.mean(fin)) if fin else float("nan"),
    }
    log(
        f"warm start: {n} samples, actor R2 {stats['actor_r2']:.3f}, critic R2 "
        f"{stats['critic_r2']:.3f}, teacher final E_rms {stats['teacher_final_e_rms_mm']:.3f} mm "
        f"({stats['collect_s']:.0f} s rollouts, {stats['train_s']:.0f} s fit)"
    )
    return stats


def train(
    scenario: str | Path | None = None,
    iterations: int | None = None,
    cells: int | None = None,
    out: str | Path | None = None,
    seed: int = 0,
    config: str | Path | dict[str, Any] | None = None,
    log: Log = print,
    log_every: int = 10,
) -> TrainResult:
    """Warm-start and PPO-train on `scenario`, export the actor to `out` (default: shipped)."""
    t_start = time.perf_counter()
    commit = git_commit()  # the code this run imports, not whatever HEAD is when it ends
    cfg = config if isinstance(config, dict) else load_train_config(config)
    cfg = copy.deepcopy(cfg)
    tr = cfg["training"]
    iterations = int(tr["iterations"] if iterations is None else iterations)
    cells = int(tr["cells"] if cells is None else cells)
    scenario_path = Path(scenario) if scenario else DEFAULT_SCENARIO
    out_path = Path(out) if out else shipped_checkpoint()
    torch.manual_seed(seed)
    loaded = load_scenario(scenario_path)
    offset = int(tr["episode_offset"]) + seed * SEED_STRIDE
    env = CalibrationVecEnv(loaded, cells, episode_offset=offset)
    runner_cfg = copy.deepcopy(cfg["runner"])
    runner = OnPolicyRunner(env, runner_cfg, log_dir=None, device="cpu")
    pre: dict[str, float] = {}
    if cfg["pretrain"].get("enabled", True):
        pre = pretrain(
            runner, env, {**cfg["pretrain"], "seed": seed}, runner_cfg["algorithm"]["gamma"], log
        )
        env.reset()
    history: list[dict[str, float]] = []
    for it in range(iterations):
        t0 = time.perf_counter()
        runner.learn(
            1, init_at_random_ep_len=bool(tr.get("init_at_random_ep_len", False)) and it == 0
        )
        fin = env.pop_finished()
        row = {
            "iteration": float(it),
            "seconds": time.perf_counter() - t0,
            "return": float(np.mean([f["return"] for f in fin])) if fin else float("nan"),
            "final_e_rms_mm": float(np.mean([f["e_final_mm"] for f in fin]))
            if fin
            else float("nan"),
            "episodes": float(len(fin)),
            "action_std": base_std(runner.alg.get_policy()),
            "learning_rate": float(runner.alg.learning_rate),
        }
        history.append(row)
        if it % log_every == 0 or it == iterations - 1:
            log(
                f"ppo {it + 1}/{iterations}: return {row['return']:.3f}, final E_rms "
                f"{row['final_e_rms_mm']:.3f} mm, std {row['action_std']:.4f}, "
                f"lr {row['learning_rate']:.1e}, {row['seconds']:.1f} s/it"
            )
    wall = time.perf_counter() - t_start
    result = TrainResult(out_path, wall, iterations, pre, history)
    actor = runner.alg.get_policy()
    meta = _metadata(cfg, loaded, scenario_path, seed, cells, env, result)
    save_actor(actor, out_path, {**meta, "git_commit": commit})
    log(f"saved {out_path} ({out_path.stat().st_size / 1024:.0f} KiB) after {wall:.0f} s")
    return result


def _metadata(
    cfg: dict[str, Any],
    loaded: Any,
    scenario_path: Path,
    seed: int,
    cells: int,
    env: CalibrationVecEnv,
    result: TrainResult,
) -> dict[str, Any]:
    actor_cfg = cfg["runner"]["actor"]
    return {
        "hidden_dims": [int(h) for h in actor_cfg["hidden_dims"]],
        "activation": str(actor_cfg["activation"]),
        "horizon": int(env.max_episode_length),
        "scenario": loaded.scenario.name,
        "scenario_file": scenario_path.name,
        "robots": [r.name for r in loaded.robots],
        "git_commit": git_commit(),
        "rsl_rl_version": version("rsl-rl-lib"),
        "seed": int(seed),
        "cells": int(cells),
        "ppo_iterations": int(result.iterations),
        "episode_offset": int(env.episode_offset),
        "train_wall_s": float(result.wall_s),
        "final_reward": float(result.final_reward),
        "pretrain": {k: float(v) for k, v in result.pretrain.items()},
        "teacher_gain": float(cfg["pretrain"]["teacher_gain"]),
        "config": cfg,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
