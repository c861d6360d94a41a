"""`fleetcal train-bank`: fit the learned selector over the memory bank (`rl_bank`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fleetcal.cells.errors import ConfigError


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser(
        "train-bank", help="fit the learned memory-bank selector (rl_bank) on regime worlds"
    )
    t.add_argument(
        "--out",
        type=Path,
        default=Path("runs/train/bank_selector.pt"),
        help="selector file (%(default)s)",
    )
    t.add_argument("--episodes", type=int, default=800, help="regime worlds (%(default)s)")
    t.add_argument("--seed", type=int, default=0, help="worlds and fit seed (%(default)s)")
    t.add_argument("--workers", type=int, default=2, help="collection processes (%(default)s)")
    t.add_argument("--epochs", type=int, default=30, help="fit epochs (%(default)s)")
    t.add_argument(
        "--restarts", type=int, default=3, help="fits from seeds seed.., best kept (%(default)s)"
    )
    t.set_defaults(func=_train_bank)


def _train_bank(args: argparse.Namespace) -> int:
    from fleetcal.policies.bank_selector import SelectorConfig, train_selector

    for name in ("episodes", "workers", "epochs", "restarts"):
        if getattr(args, name) < 1:
            raise ConfigError(
                "<command line>", f"--{name}", f"must be >= 1, got {getattr(args, name)}"
            )
    if args.seed < 0:
        raise ConfigError("<command line>", "--seed", f"must be >= 0, got {args.seed}")
    cfg = SelectorConfig(
        episodes=args.episodes,
        epochs=args.epochs,
        seed=args.seed,
        workers=args.workers,
        restarts=args.restarts,
    )
    train_selector(args.out, cfg)
    return 0
