"""`fleetcal train`: train the EKF-steering calibration policy with rsl-rl's PPO runner."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fleetcal.cli.path_args import path_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser("train", help="train the RL calibration policy (rsl-rl PPO)")
    t.add_argument(
        "--config", type=path_arg, help="training config YAML (default: the shipped one)"
    )
    t.add_argument("--iterations", type=int, help="PPO iterations (default: from the config)")
    t.add_argument(
        "--log-dir",
        type=path_arg,
        help="TensorBoard logs and model_*.pt (default: runs/train/<time>)",
    )
    t.add_argument(
        "--out", type=path_arg, help="exported policy (default: <log dir>/calibration_policy.pt)"
    )
    t.add_argument("--resume", type=path_arg, help="an rsl-rl model_*.pt to continue from")
    t.add_argument("--seed", type=int, help="training seed (default: the config's, else 0)")
    t.add_argument(
        "--max-wall-s",
        type=float,
        help="stop after this wall time, then export (checked between the warm-start phases "
        "and PPO chunks: a phase begun runs to its end; default: the config's max_wall_s, "
        "1140 s in the shipped one)",
    )
    t.add_argument(
        "--reward",
        choices=["multi_objective", "sparse", "time_weighted"],
        help="reward variant (default: the config's)",
    )
    t.add_argument(
        "--no-warm-start",
        action="store_true",
        help="PPO from the baseline: skip the config's imitation and branching fits (minutes "
        "of paired rollouts); a quick first run, and what --actor gru needs",
    )
    t.add_argument("--no-neighbours", action="store_true", help="ablation: no neighbour stats")
    t.add_argument("--per-arm-critic", action="store_true", help="ablation: no cell critic")
    t.add_argument(
        "--actor",
        choices=["mlp", "gru"],
        default="mlp",
        help="actor network: feed-forward (mlp, the config's) or recurrent (gru: the warm "
        "start fits an mlp only, so with --no-warm-start or --resume)",
    )
    t.add_argument(
        "--estimator",
        choices=["ekf", "ekf_elastic", "mhe_elastic", "mhe_fading"],
        help="the filter the policy steers (default: the config's)",
    )
    t.set_defaults(func=_train)


def _train(args: argparse.Namespace) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import at_least, output_dir, torch_file
    from fleetcal.cli.shipped_outputs import not_shipped, warn_replaced
    from fleetcal.policies.train_resume import (
        check_resume_file,
        check_resume_settings,
        unmake_run_folder,
    )
    from fleetcal.policies.training import (
        check_train_config,
        load_train_config,
        recurrent_actor,
        train,
    )

    for p, what in ((args.config, "--config"), (args.resume, "--resume")):
        if p is not None and p.is_dir():
            raise ConfigError(p, what, "is a folder; expected a file")
        if p is not None and not p.is_file():
            raise ConfigError(p, what, "file not found")
    at_least(args.iterations, "--iterations", 0)
    at_least(args.seed, "--seed", 0)
    torch_file(args.out, "--out")
    if args.max_wall_s is not None and not args.max_wall_s > 0:
        raise ConfigError(None, "--max-wall-s", f"must be > 0 (got {args.max_wall_s:g})")
    cfg = load_train_config(args.config)
    tr = cfg["training"]
    if args.max_wall_s is not None:
        tr["max_wall_s"] = args.max_wall_s
    if args.reward:
        cfg.setdefault("reward", {})["kind"] = args.reward
    tr["neighbours"] = tr.get("neighbours", True) and not args.no_neighbours
    tr["cell_critic"] = tr.get("cell_critic", True) and not args.per_arm_critic
    if args.estimator:
        tr["estimator"] = args.estimator
    if args.no_warm_start:
        tr.pop("imitation", None)
        tr.pop("branching", None)
        if (tr.get("iterations", 0) if args.iterations is None else args.iterations) == 0:
            raise ConfigError(
                None, "--no-warm-start", "trains nothing without PPO iterations: give "
                "--iterations N (the config has 0: its policy is the warm start alone)",
            )  # fmt: skip
    if args.actor == "gru":
        cfg["runner"]["actor"] = recurrent_actor(cfg["runner"]["actor"])
    seed = int(tr.get("seed", 0)) if args.seed is None else args.seed
    try:
        check_train_config(cfg, resuming=args.resume is not None)
    except ValueError as exc:
        raise ConfigError(args.config or "the shipped train_config.yaml", "", str(exc)) from None
    if args.resume is not None:  # before any folder is made or network printed
        check_resume_file(args.resume)
        check_resume_settings(args.resume, cfg)
    # where the results go, made and checked now: not found out after the training
    not_shipped(args.log_dir, "--log-dir")
    not_shipped(args.out, "--out")
    made = args.log_dir is not None and not args.log_dir.exists()
    if args.log_dir is not None:
        output_dir(args.log_dir, "--log-dir")
    if args.out is not None:
        if args.out.is_dir():
            raise ConfigError(args.out, "--out", "is a folder; expected a file name")
        output_dir(args.out.parent, "--out")
    warn_replaced(args.out)
    if args.log_dir is not None and args.resume is None:
        _warn_earlier_training(args.log_dir, args.out)
    from fleetcal.cli.interrupts import interrupted
    from fleetcal.policies.training import run_paths

    log_dir, _ = run_paths(args.log_dir, args.out, time.strftime("%Y%m%d-%H%M%S"))
    try:
        res = train(cfg, args.iterations, args.out, log_dir, seed, args.resume)
    except ConfigError:  # refused before training (another network): not a folder of ours
        unmake_run_folder(args.log_dir, made)
        raise
    except (KeyboardInterrupt, SystemError) as exc:
        if not interrupted(exc):
            raise
        print(f"interrupted: {_where_to_resume(log_dir, _settings_flags(args))}", file=sys.stderr)
        return 130
    print(f"trained in {res.wall_s:.0f} s; {_final_return(res.final_reward)}")
    print(f"checkpoint: {res.checkpoint}")
    return 0


def _settings_flags(args: argparse.Namespace) -> str:
    """The options this run was given that a resume must repeat (its network and filter)."""
    flags = [f"--config {args.config}"] if args.config is not None else []
    flags += [f"--estimator {args.estimator}"] if args.estimator else []
    flags += [f"--reward {args.reward}"] if args.reward else []
    flags += ["--actor gru"] if args.actor == "gru" else []
    flags += ["--no-neighbours"] if args.no_neighbours else []
    flags += ["--per-arm-critic"] if args.per_arm_critic else []
    return "".join(f" {f}" for f in flags)


def _where_to_resume(log_dir: Path, flags: str = "") -> str:
    """What an interrupted training left, and the command that continues it (flags: the
    run's own settings options, repeated)."""

    def number(p: Path) -> int:
        tail = p.stem.removeprefix("model_")
        return int(tail) if tail.isdigit() else -1

    models = sorted(log_dir.glob("model_*.pt"), key=number)
    if not models:
        return f"no checkpoint in {log_dir} yet (stopped in the warm start or the first chunk)"
    good = log_dir / "model_good.pt"
    best = good if good.is_file() else models[-1]
    return (
        f"{log_dir} holds {', '.join(p.name for p in models)}; "
        f"`fleetcal train --resume {best} --iterations N{flags}` continues from {best.name}"
    )


def _warn_earlier_training(log_dir: Path, out: Path | None) -> None:
    """A log dir that holds another run's checkpoints: this run writes over them."""
    earlier = sorted(p.name for p in log_dir.glob("model_*.pt"))
    policy = log_dir / "calibration_policy.pt"
    if policy.is_file() and out is None:
        earlier.append(policy.name)
    if earlier:
        shown = ", ".join(earlier[:4]) + (", ..." if len(earlier) > 4 else "")
        print(
            f"warning: {log_dir} holds an earlier training run ({shown}); this run writes over"
            " its files (--log-dir elsewhere keeps them)",
            file=sys.stderr,
        )


def _final_return(value: float) -> str:
    """The closing line's return: NaN means no episode ended in the iterations run."""
    if value != value:
        return "no episode finished, so no mean episode return (run more --iterations)"
    return f"final mean episode return {value:.3f}"
