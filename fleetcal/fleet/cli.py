"""`fleetcal`: run | report | bench | coordinator | factory | train | evaluate.

Bad input (ConfigError) prints one clear line naming file, line and field and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from rich.console import Console

from fleetcal.cells.errors import ConfigError

EXIT_BAD_INPUT = 2
# Subcommand providers: module -> function taking the subparsers (or bench subparsers).
PROVIDERS = (
    "fleetcal.fleet.coordinator_cli",
    "fleetcal.fleet.train_cli",
    "fleetcal.fleet.factory_cli",
)
BENCH_PROVIDERS = (
    ("fleetcal.fleet.bench_cell", "add_bench_cell"),
    ("fleetcal.fleet.coordinator_cli", "add_bench_fleet"),
    ("fleetcal.fleet.bench_core", "add_bench_core"),
)


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _run(args: argparse.Namespace) -> int:
    from fleetcal.fleet.run_command import run_command

    return run_command(args)


def _report(args: argparse.Namespace) -> int:
    from fleetcal.fleet.run_command import report_command

    return report_command(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fleetcal", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a cell scenario YAML: tables, results.json, plots")
    r.add_argument("scenario", type=Path)
    r.add_argument("--episodes", type=int, help="seeds per calibrator (overrides the file)")
    r.add_argument("--iterations", type=int, help="iterations per episode (overrides the file)")
    r.add_argument("--out", type=Path, help="output directory (default: the scenario's output.dir)")
    r.add_argument("--calibrators", type=_csv, help="comma list of calibrator names to run")
    r.add_argument("--workers", type=int, default=1, help="worker processes (results unchanged)")
    r.add_argument(
        "--telemetry",
        metavar="ENDPOINT",
        help="publish robot telemetry to a coordinator, e.g. tcp/127.0.0.1:7447",
    )
    r.add_argument("--no-plots", action="store_true")
    r.set_defaults(func=_run)
    rep = sub.add_parser("report", help="rebuild tables and plots from saved results; compare runs")
    rep.add_argument("dirs", type=Path, nargs="+")
    rep.add_argument("--no-plots", action="store_true")
    rep.set_defaults(func=_report)
    bench = sub.add_parser("bench", help="scaling benchmarks").add_subparsers(
        dest="bench", required=True
    )
    for module, fn in BENCH_PROVIDERS:
        _provide(module, fn, bench)
    for module in PROVIDERS:
        _provide(module, "register", sub)
    return p


def _provide(module: str, fn: str, subparsers: argparse._SubParsersAction) -> None:
    """Subcommands live next to what they drive; each module registers its own."""
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            return
        raise
    getattr(mod, fn)(subparsers)


def main(argv: list[str] | None = None) -> int:
    console = Console(stderr=True)
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        console.print(f"[bold red]error:[/] {exc.describe()}", highlight=False, soft_wrap=True)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
