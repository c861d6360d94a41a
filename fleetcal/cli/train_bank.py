"""`fleetcal train-bank`: fit the learned selector over the memory bank (`rl_bank`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import output_file, torch_file
from fleetcal.cli.path_args import path_arg
from fleetcal.cli.shipped_outputs import not_shipped, warn_replaced


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser(
        "train-bank", help="fit the learned memory-bank selector (rl_bank) on regime worlds"
    )
    t.add_argument(
        "--out",
        type=path_arg,
        default=Path("runs/train/bank_selector.pt"),
        help="selector file (%(default)s)",
    )
    t.add_argument("--episodes", type=int, default=800, help="regime worlds (%(default)s)")
    t.add_argument("--seed", type=int, default=0, help="worlds and fit seed (%(default)s)")
    t.add_argument("--workers", type=int, default=2, help="worker processes (%(default)s)")
    t.add_argument(
        "--memory",
        choices=("gru", "mlp"),
        default="gru",
        help="the net: a GRU over the episode's updates, or an MLP over one (%(default)s)",
    )
    t.add_argument("--epochs", type=int, help="fit epochs (default: 100 for gru, 30 for mlp)")
    t.add_argument(
        "--restarts", type=int, default=3, help="fits from seeds seed.., best kept (%(default)s)"
    )
    t.add_argument(
        "--objective",
        choices=("expected", "blend"),
        help="fit the error of the softmax's blend of the members, which rl_bank reports "
        "(gru only; the default for gru), or the expected cost of one member drawn from it "
        "(the default for mlp)",
    )
    t.add_argument(
        "--no-neighbours",
        dest="neighbours",
        action="store_false",
        help="ablation: the cell neighbours' block at zero, in training and wherever the "
        "file is deployed",
    )
    t.add_argument(
        "--no-robust-prior",
        dest="robust_prior",
        action="store_false",
        help="the members' window re-solve weighs its prior quadratically (before version 13) "
        "instead of under the soft-L1 loss, as lm_elastic does (recorded in the file; rl_bank "
        "deploys what it was trained on)",
    )
    t.add_argument(
        "--regimes",
        type=path_arg,
        metavar="YAML",
        help="regime-range overrides for the training worlds (keys of policies.regimes."
        "RegimeRanges, e.g. p_production_path: 0.5)",
    )
    t.set_defaults(func=_train_bank)


def _read_regimes(path: Path) -> dict:
    """The overrides file as a checked dict; every problem names the file and the key."""
    import yaml

    from fleetcal.policies.regimes import RegimeRanges

    if path.is_dir():
        raise ConfigError(path, "--regimes", "is a folder; expected a regimes file")
    if not path.is_file():
        raise ConfigError(path, "--regimes", "file not found")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(path, "--regimes", f"not YAML: {exc}".splitlines()[0]) from exc
    if not isinstance(doc, dict):
        raise ConfigError(path, "--regimes", "expected a mapping of RegimeRanges keys")
    try:
        RegimeRanges.from_dict(doc)
    except (TypeError, ValueError) as exc:
        raise ConfigError(path, "regimes", str(exc)) from exc
    return doc


def _train_bank(args: argparse.Namespace) -> int:
    from fleetcal.policies.bank_selector import SelectorConfig, train_selector

    for name in ("episodes", "workers", "epochs", "restarts"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise ConfigError(None, f"--{name}", f"must be >= 1, got {getattr(args, name)}")
    if args.seed < 0:
        raise ConfigError(None, "--seed", f"must be >= 0, got {args.seed}")
    torch_file(args.out, "--out")
    objective = args.objective or ("blend" if args.memory == "gru" else "expected")
    if objective == "blend" and args.memory != "gru":
        raise ConfigError(None, "--objective", "blend needs --memory gru")
    cfg = SelectorConfig(
        episodes=args.episodes,
        memory=args.memory,
        epochs=args.epochs,
        seed=args.seed,
        workers=args.workers,
        restarts=args.restarts,
        regimes=_read_regimes(args.regimes) if args.regimes else None,
        objective=objective,
        neighbours=args.neighbours,
        robust_prior=args.robust_prior,
    )
    not_shipped(args.out, "--out")
    replaces = args.out.is_file()
    output_file(args.out, "--out")  # checked now, after the rest: the collection takes minutes
    if replaces:  # said before the work, as `fleetcal run` says it of results.json
        warn_replaced(args.out)
    train_selector(args.out, cfg)
    return 0
