"""`fleetcal bench policy`'s arguments, apart from the benchmark: building the CLI parser must
not import torch and rsl-rl (seconds on a loaded machine) for every other command."""

from __future__ import annotations

import argparse
from pathlib import Path


def _run(args: argparse.Namespace) -> int:
    from fleetcal.bench.policy import main_from_args

    return main_from_args(args)


def add_bench_policy(bench_subparsers: argparse._SubParsersAction) -> None:
    p = bench_subparsers.add_parser("policy", help="learned calibrator latency and env speed")
    p.add_argument("--checkpoint", type=Path, help="policy file (default: the shipped one)")
    p.add_argument("--selector", type=Path, help="bank selector file (default: the shipped one)")
    p.add_argument("--reps", type=int, default=2000, help="timed decisions per case (default 2000)")
    p.add_argument(
        "--updates", type=int, default=200, help="full updates, the first 5 untimed (default 200)"
    )
    p.add_argument(
        "--cells", default="1,4,16", help="env throughput: comma-separated K (default 1,4,16)"
    )
    p.add_argument("--env-steps", type=int, default=60, help="env steps per K (default 60)")
    p.add_argument(
        "--out", type=Path, default=Path("runs/bench_policy"), metavar="DIR", help="%(default)s"
    )
    p.set_defaults(func=_run)
