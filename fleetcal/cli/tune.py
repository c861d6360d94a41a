"""`fleetcal tune`: search the classic calibrators' tuning grid per scenario on Ray Tune and
write the best settings, with every trial recorded (experiments/tuning.py)."""

from __future__ import annotations

import argparse
import sys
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
    t.add_argument(
        "--resume",
        action="store_true",
        help="keep the trials --out/trials.jsonl holds for this grid and seed count (a search "
        "stopped by Ctrl-C) and run only the rest",
    )
    t.set_defaults(func=_tune, engine="ray", ray_needed_by="fleetcal tune")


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
    for f in files:  # bad input fails before Ray starts (tune runs its grid, not their rows)
        load_scenario(f)
    return files


def _tune(args: argparse.Namespace) -> int:
    from fleetcal.cells.option_values import output_dir, warn_replaced
    from fleetcal.experiments.tuning import (
        BEST_FILE,
        TRIALS_FILE,
        TuneRequest,
        all_jobs,
        grid,
        kept_trials,
        write_search,
        write_trials,
    )

    at_least(args.seeds, "--seeds")
    rows = grid(args.kinds)
    spec = engine_spec(args)
    files = _scenario_files(args)
    out = output_dir(args.out, "--out")  # before Ray starts: a file there is one line
    req = TuneRequest(files, out, args.seeds, args.kinds, spec.workers, spec.address)
    jobs = all_jobs(req, rows)
    kept, todo, other = kept_trials(req, jobs) if args.resume else ([], jobs, 0)
    names = [r.name for r in rows]
    for t in kept:  # the grid's order, whatever grid wrote it
        t["index"] = names.index(t["row"]["name"])
    if not args.resume:
        for name in (TRIALS_FILE, BEST_FILE):
            warn_replaced(out / name, "this search replaces it (--resume keeps its trials)")
    t0 = time.perf_counter()
    print(f"tune: {len(files)} scenarios x {len(rows)} grid points x {args.seeds} seeds")
    if kept:
        print(f"tune: {len(kept)} trials kept from {out / TRIALS_FILE}, {len(todo)} to run")
    if other:
        print(
            f"warning: {other} trials in {out / TRIALS_FILE} are of another grid, seed count, "
            "scenario file or code version; this search replaces them",
            file=sys.stderr,
        )
    found: list = []
    failed = None
    if todo:
        from fleetcal.experiments.tune_ray import search

        found, failed = search(req, rows, todo)
    trials = kept + found
    if failed:  # the finished trials are kept for --resume, then the failure is said
        write_trials(req, trials)
        raise ConfigError(
            None,
            "fleetcal tune",
            f"{failed} ({len(trials)} finished trials are in "
            f"{out / TRIALS_FILE}; --resume keeps them)",
        )
    if len(trials) < len(jobs):  # Ctrl-C: Tune stopped and returned what finished
        write_trials(req, trials)
        print(
            f"interrupted: {len(trials)} of {len(jobs)} trials are in {out / TRIALS_FILE}; "
            "the same command with --resume runs only the rest (best.json needs them all)",
            file=sys.stderr,
        )
        return 130
    doc = write_search(req, rows, trials)
    for stem, s in doc["scenarios"].items():
        best = s["best"]
        what = f"{best['name']}  E_T {best['e_t_mm']:.4f} mm" if best else "no buildable seed"
        print(f"{stem:<32} {what}")
    print(f"best: {args.out / BEST_FILE} ({time.perf_counter() - t0:.0f} s)")
    return 0
