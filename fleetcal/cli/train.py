"""`fleetcal train`: train the RL calibration policy with rsl-rl's PPO runner."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser("train", help="train the RL calibration policy (rsl-rl PPO)")
    t.add_argument("--scenario", type=Path, help="training scenario (default: the shipped one)")
    t.add_argument("--iterations", type=int, help="PPO iterations (default: train_config.yaml)")
    t.add_argument("--cells", type=int, help="parallel cells (default: train_config.yaml)")
    t.add_argument("--out", type=Path, help="checkpoint path (default: the shipped checkpoint)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--config", type=Path, help="training config YAML (rsl-rl runner format)")
    t.set_defaults(func=_train)


def _train(args: argparse.Namespace) -> int:
    from fleetcal.policies.training import train

    res = train(args.scenario, args.iterations, args.cells, args.out, args.seed, args.config)
    print(f"trained in {res.wall_s:.0f} s; final mean episode return {res.final_reward:.3f}")
    print(f"checkpoint: {res.checkpoint}")
    return 0
