"""`fleetcal bench core | cell | fleet`: the scaling benchmarks.

Each benchmark module in fleetcal.bench defines its own options next to what it measures;
this module only gathers them under one `bench` command.
"""

from __future__ import annotations

import argparse


def _run_fleet(args: argparse.Namespace) -> int:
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
        help="output folder for JSON and PNG (default runs/bench)",
    )
    p.add_argument("--rate-hz", type=float, default=10.0, help="telemetry rate per robot")
    p.add_argument("--duration-s", type=float, default=10.0, help="measured time per size")
    p.add_argument("--cell-size", type=int, default=10, help="robots per cell")
    p.add_argument("--no-batch", action="store_true", help="one sample per record")
    p.add_argument("--procs", type=int, default=2, help="robot simulator processes")
    p.add_argument(
        "--shards",
        metavar="LIST",
        help="sharded fleet: comma-separated shard counts, e.g. 1,2,4; each shard a coordinator "
        "process behind the routers (default: one coordinator, no router)",
    )
    p.add_argument(
        "--routers", type=int, default=1, metavar="M", help="zenoh routers with --shards"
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
