"""`fleetcal bench core | cell | fleet`: the scaling benchmarks.

Each benchmark module in fleetcal.bench defines its own options next to what it measures;
this module only gathers them under one `bench` command.
"""

from __future__ import annotations

import argparse
import math

MIN_DURATION_S = 2.0
MAX_DURATION_S = 86_400.0  # a day per fleet size: longer is a soak test, not a benchmark


def _check_fleet_numbers(args: argparse.Namespace) -> None:
    """Values the benchmark cannot run with, refused before any process starts."""
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import at_least

    if not 0 < args.rate_hz < math.inf:
        raise ConfigError(None, "--rate-hz", f"must be > 0 and finite (got {args.rate_hz:g})")
    if not MIN_DURATION_S <= args.duration_s <= MAX_DURATION_S:
        why = (
            f"must be {MIN_DURATION_S:g} to {MAX_DURATION_S:g} seconds (the first second warms"
            f" up; got {args.duration_s:g})"
        )
        raise ConfigError(None, "--duration-s", why)
    at_least(args.cell_size, "--cell-size")
    at_least(args.procs, "--procs")
    at_least(args.routers, "--routers")
    if args.routers != 1 and args.shards is None:
        raise ConfigError(None, "--routers", "needs --shards (routers front the shards)")


def _run_fleet(args: argparse.Namespace) -> int:
    _check_fleet_numbers(args)
    if args.shards is not None:
        from fleetcal.bench.fleet_shards import main_from_args
    else:
        from fleetcal.bench.fleet import main_from_args

    return main_from_args(args)


def add_bench_fleet(bench_subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench fleet``: telemetry throughput, loss, decision latency and CPU per fleet size."""
    p = bench_subparsers.add_parser("fleet", help="benchmark the coordinator against fleet size")
    p.add_argument(
        "--robots",
        default="10,100,1000,5000",
        help="comma-separated fleet sizes (default 10,100,1000,5000)",
    )
    p.add_argument(
        "--out",
        default="runs/bench",
        metavar="DIR",
        help="output folder: bench_fleet.json and .png, or bench_fleet_shards.json with "
        "--shards (default runs/bench)",
    )
    p.add_argument(
        "--rate-hz", type=float, default=10.0, help="telemetry rate per robot, Hz (default 10)"
    )
    p.add_argument(
        "--duration-s", type=float, default=10.0, help="measured seconds per size (default 10)"
    )
    p.add_argument("--cell-size", type=int, default=10, help="robots per cell (default 10)")
    p.add_argument("--no-batch", action="store_true", help="one sample per record")
    p.add_argument("--procs", type=int, default=2, help="robot simulator processes (default 2)")
    p.add_argument(
        "--shards",
        metavar="LIST",
        help="sharded fleet: comma-separated shard counts, e.g. 1,2,4; each shard a coordinator "
        "process behind the routers (default: one coordinator, no router)",
    )
    p.add_argument(
        "--routers",
        type=int,
        default=1,
        metavar="M",
        help="zenoh routers with --shards (default 1)",
    )
    p.set_defaults(func=_run_fleet)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``bench`` with its three benchmarks."""
    from fleetcal.bench.cell import add_bench_cell
    from fleetcal.bench.core import add_bench_core
    from fleetcal.bench.policy_args import add_bench_policy

    bench = subparsers.add_parser("bench", help="scaling benchmarks").add_subparsers(
        dest="bench", required=True
    )
    add_bench_cell(bench)
    add_bench_fleet(bench)
    add_bench_core(bench)
    add_bench_policy(bench)
