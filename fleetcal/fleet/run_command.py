"""The `run` and `report` commands: glue between the CLI, the runner, tables and plots."""

from __future__ import annotations

import argparse
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.fleet.plots import write_all
from fleetcal.fleet.report import comparison_table, load_results, print_report
from fleetcal.fleet.runner import RunRequest, run_scenario, write_results


def _check_numbers(args: argparse.Namespace) -> None:
    if args.episodes is not None and args.episodes < 1:
        raise ConfigError(None, "--episodes", f"must be >= 1 (got {args.episodes})")
    if args.iterations is not None and args.iterations < 1:
        raise ConfigError(None, "--iterations", f"must be >= 1 (got {args.iterations})")
    if args.workers < 1:
        raise ConfigError(None, "--workers", f"must be >= 1 (got {args.workers})")


def make_console() -> Console:
    """Tables are wide: give pipes and CI logs room instead of rich's 80-column default."""
    console = Console()
    if not console.is_terminal:
        console = Console(width=170)
    return console


def run_command(args: argparse.Namespace) -> int:
    console = make_console()
    _check_numbers(args)
    loaded = load_scenario(args.scenario)
    sc = loaded.scenario
    out = args.out or Path(sc.output.dir.format(name=sc.name))
    req = RunRequest(
        args.scenario, args.episodes, args.iterations, out, args.calibrators, args.workers
    )
    telemetry = getattr(args, "telemetry", None)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task(f"{sc.name}", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        doc = run_scenario(req, progress, telemetry=telemetry)
    path = write_results(doc, out)
    print_report(doc, console)
    if sc.output.plots and not args.no_plots:
        for p in write_all(doc, out):
            console.print(f"plot: {p}")
    console.print(
        f"results: {path}  (wall {doc['wall_time_s']:.1f} s, {len(doc['episodes'])} episode runs)"
    )
    return 0


def report_command(args: argparse.Namespace) -> int:
    console = make_console()
    docs = [(str(d), load_results(d)) for d in args.dirs]
    for label, doc in docs:
        console.rule(label)
        print_report(doc, console)
        if not args.no_plots:
            base = Path(label)
            for p in write_all(doc, base if base.is_dir() else base.parent):
                console.print(f"plot: {p}")
    if len(docs) > 1:
        console.print(comparison_table(docs))
    return 0
