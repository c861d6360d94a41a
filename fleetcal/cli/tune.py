"""`fleetcal tune`: search the classic calibrators' tuning grid per scenario on Ray Tune and
write the best settings, with every trial recorded (experiments/tuning.py)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import at_least
from fleetcal.cli.engine_options import engine_spec
from fleetcal.cli.path_args import path_arg


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser(
        "tune", help="search the classics' tuning grid per scenario on Ray Tune (fleetcal[ray])"
    )
    t.add_argument(
        "scenarios",
        nargs="?",
        help="a scenario YAML (or shipped name) or a folder of them "
        "(default: the shipped regime suite)",
    )
    t.add_argument(
        "--seeds", type=int, default=50, help="paired suite seeds per trial (default: 50)"
    )
    t.add_argument("--scenarios", dest="names", type=_csv, help="folder: comma list of stems")
    t.add_argument(
        "--kinds",
        type=_csv,
        help="comma list of calibrator kinds to tune (default: every kind of the grid)",
    )
    t.add_argument(
        "--out", type=path_arg, default=Path("runs/tune"), help="output folder (default: runs/tune)"
    )
    t.add_argument("--address", help="an existing Ray cluster (default: start a local one)")
    t.add_argument("--workers", type=int, help="CPUs of the local Ray cluster (default: all)")
    t.set_defaults(func=_tune, engine="ray")


def _scenario_files(args: argparse.Namespace) -> list[Path]:
    from fleetcal.cells.scenario_catalog import resolve, scenarios_dir
    from fleetcal.cells.scenario_loader import load_scenario
    from fleetcal.experiments.suite import suite_files

    target = args.scenarios
    if target is None or Path(target).is_dir():
        files = suite_files(Path(target) if target else scenarios_dir() / "suite", args.names)
    else:
        if args.names:
            raise ConfigError(None, "--scenarios", "only means something with a folder")
        files = [Path(resolve(target))]
    for f in files:
        load_scenario(f)  # bad input fails before Ray starts
    return files


def _tune(args: argparse.Namespace) -> int:
    from fleetcal.experiments.tuning import BEST_FILE, TuneRequest, grid, write_search

    at_least(args.seeds, "--seeds")
    rows = grid(args.kinds)
    spec = engine_spec(args)
    files = _scenario_files(args)
    req = TuneRequest(files, args.out, args.seeds, args.kinds, spec.workers, spec.address)
    t0 = time.perf_counter()
    from fleetcal.experiments.tune_ray import search

    print(f"tune: {len(files)} scenarios x {len(rows)} grid points x {args.seeds} seeds")
    doc = write_search(req, rows, search(req, rows))
    for stem, s in doc["scenarios"].items():
        best = s["best"]
        what = f"{best['name']}  E_T {best['e_t_mm']:.4f} mm" if best else "no buildable seed"
        print(f"{stem:<32} {what}")
    print(f"best: {args.out / BEST_FILE} ({time.perf_counter() - t0:.0f} s)")
    return 0
