"""``fleetcal factory SCENARIO``: the fleet_factory scheduler comparison (fleet/factory.py)."""

from __future__ import annotations

import os

# Small linear solves only: a BLAS thread pool just fights the zenoh threads on few cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
from pathlib import Path

from fleetcal.cli.path_args import path_arg


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def default_out(scenario: str | Path) -> Path:
    """Each scenario's comparison in a folder of its own, so one never replaces another's."""
    stem = Path(scenario).stem
    return Path("runs") / (stem if stem.endswith("factory") else f"{stem}_factory")


def _schedulers(given: list[str] | None, settings) -> list[str]:
    """--schedulers checked against the settings: known names, each once, at least one."""
    from fleetcal.cells.errors import ConfigError

    if given is None:
        return list(settings.default_schedulers)
    if not given:
        raise ConfigError(None, "--schedulers", "empty: name at least one scheduler")
    unknown = [s for s in given if s not in settings.schedulers]
    if unknown:
        known = sorted(settings.schedulers)
        raise ConfigError(None, "--schedulers", f"unknown {unknown}; known: {known}")
    twice = sorted({s for s in given if given.count(s) > 1})
    if twice:
        raise ConfigError(None, "--schedulers", f"names {twice} more than once: list each once")
    return given


def _left_from_earlier(out: Path, settings, schedulers: list[str]) -> str:
    """The per-scheduler folders in out of schedulers this run leaves out: an earlier run's,
    kept (never deleted) but no longer in factory.json."""
    stale = sorted(d.name for d in out.iterdir() if d.is_dir() and d.name in settings.schedulers)
    stale = [n for n in stale if n not in schedulers]
    if not stale:
        return ""
    names = ", ".join(f"{n}/" for n in stale)
    return f"; {names} (of schedulers this run leaves out) stay, outside its results"


def _run(args: argparse.Namespace) -> int:
    from rich.markup import escape
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import at_least, output_dir
    from fleetcal.cells.scenario_catalog import resolve
    from fleetcal.cells.scenario_loader import load_scenario
    from fleetcal.cli.run import make_console
    from fleetcal.experiments.factory import compare, table
    from fleetcal.experiments.factory_settings import load_settings, settings_path

    console = make_console()
    args.scenario = resolve(args.scenario)
    load_scenario(args.scenario)  # a missing or bad file is the first and only line
    at_least(args.iterations, "--iterations")
    if args.settings is not None and args.settings.is_dir():
        raise ConfigError(args.settings, "--settings", "is a folder; expected a settings file")
    if args.settings is not None and not args.settings.is_file():
        raise ConfigError(args.settings, "--settings", "file not found")
    settings = load_settings(args.scenario, args.settings)
    if args.settings is None and not settings_path(args.scenario).is_file():
        console.print(
            f"[bold yellow]note:[/] no {settings_path(args.scenario)}: using the built-in floor "
            f"({len(settings.cells)} cells, schedulers {settings.default_schedulers}); give "
            "--settings FILE or copy one with `fleetcal scenarios --copy fleet_factory`",
            highlight=False,
        )
    schedulers = _schedulers(args.schedulers, settings)
    out = output_dir(args.out or default_out(args.scenario), "--out")
    earlier = out / "factory.json"
    if earlier.exists():
        console.print(
            f"[bold yellow]warning:[/] {escape(str(earlier))} holds an earlier comparison; "
            f"this run replaces it{_left_from_earlier(out, settings, schedulers)}",
            highlight=False,
            soft_wrap=True,
        )
    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), console=console
    ) as bar:
        tasks = {s: bar.add_task(s, total=None) for s in schedulers}
        doc = compare(
            args.scenario,
            settings,
            schedulers,
            out,
            args.iterations,
            lambda s, d, t: bar.update(tasks[s], completed=d, total=t),
        )
    console.print(table(doc))
    console.print(f"results: {out / 'factory.json'}  (wall {doc['wall_time_s']:.1f} s)")
    bad = sum(r["constraint_violations"]["total"] for r in doc["schedulers"].values())
    return 1 if bad else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``factory``: schedulers compared end to end against the coordinator daemon."""
    p = subparsers.add_parser(
        "factory",
        help="compare recalibration schedulers on a simulated factory floor",
        description="Run a floor of cells (the scenario's cell, copied per the sibling "
        "<stem>.factory.yml) against a fresh coordinator daemon per scheduler; report "
        "out-of-tolerance time, downtime, calibrations and constraint violations.",
    )
    p.add_argument(
        "scenario",
        help="cell scenario YAML or shipped name (e.g. fleet_factory)",
    )
    p.add_argument("--schedulers", type=_csv, help="comma list (default: the settings' default)")
    p.add_argument(
        "--out",
        type=path_arg,
        metavar="DIR",
        help="folder for factory.json and traces.json (default runs/<scenario stem>_factory; "
        "runs/fleet_factory for fleet_factory)",
    )
    p.add_argument("--iterations", type=int, help="scored iterations (default: the scenario's)")
    p.add_argument(
        "--settings",
        type=path_arg,
        metavar="FILE",
        help="factory settings (default: <scenario stem>.factory.yml next to it)",
    )
    p.set_defaults(func=_run)


def main(argv: list[str] | None = None) -> int:
    from fleetcal.cli.standalone import run_standalone

    return run_standalone(register, argv)


if __name__ == "__main__":
    sys.exit(main())
