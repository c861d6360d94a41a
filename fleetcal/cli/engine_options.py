"""--engine, --address and --workers, shared by the commands that run sweeps (run, evaluate,
tune), checked the same way everywhere before any episode runs."""

from __future__ import annotations

import argparse
import os

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import at_least
from fleetcal.experiments.engine import ENGINES, EngineSpec, check_address, check_ray_installed

#: More worker processes than this is a typo, not a sweep (each one forks and compiles).
MAX_WORKERS = 512


def add_engine_options(p: argparse.ArgumentParser, workers_help: str) -> None:
    p.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help="where episodes run: local processes, or Ray tasks (needs fleetcal[ray]); "
        "results are the same",
    )
    p.add_argument(
        "--address",
        help="with --engine ray: an existing Ray cluster (e.g. auto, ray://head:10001); "
        "default: start a local one of --workers CPUs",
    )
    p.add_argument("--workers", type=int, help=workers_help)


def engine_spec(args: argparse.Namespace, local_default: int = 1) -> EngineSpec:
    """The checked engine; --workers defaults to `local_default` locally and to every CPU of
    this machine for a local Ray cluster."""
    at_least(args.workers, "--workers")
    if args.workers is not None and args.workers > MAX_WORKERS:
        raise ConfigError(
            None, "--workers", f"at most {MAX_WORKERS} (got {args.workers}); this machine has "
            f"{os.cpu_count()} CPUs",
        )  # fmt: skip
    if args.engine != "ray":
        if args.address is not None:
            raise ConfigError(None, "--address", "only means something with --engine ray")
        return EngineSpec("local", args.workers or local_default)
    check_ray_installed(getattr(args, "ray_needed_by", "--engine"))
    if args.address is not None:
        check_address(args.address)
        if args.workers is not None:
            raise ConfigError(
                None, "--workers", "the cluster at --address sets its own size; leave it out"
            )
        return EngineSpec("ray", 1, args.address)
    return EngineSpec("ray", args.workers or os.cpu_count() or 1)
