"""`fleetcal report`: rebuild tables and plots from saved results, and compare runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from fleetcal.cli.path_args import path_arg
from fleetcal.cli.run import make_console


def register(subparsers: argparse._SubParsersAction) -> None:
    rep = subparsers.add_parser(
        "report", help="rebuild tables and plots from saved results; compare runs"
    )
    rep.add_argument(
        "dirs",
        type=path_arg,
        nargs="+",
        help="run folders (or results.json files); several: compared",
    )
    rep.add_argument("--no-plots", action="store_true", help="tables only; rewrite no PNG")
    rep.set_defaults(func=report_command)


def report_command(args: argparse.Namespace) -> int:
    from fleetcal.cells.option_values import files_in
    from fleetcal.experiments.plot_names import PLOT_FILES
    from fleetcal.experiments.plots import write_all
    from fleetcal.experiments.report import (
        comparison_table,
        damaged_results,
        load_results,
        print_report,
    )

    console = make_console()
    docs = [(str(d), load_results(d)) for d in args.dirs]
    if not args.no_plots:  # before any table: a folder named like a plot fails here, not midway
        for label, _ in docs:
            base = Path(label)
            files_in(base if base.is_dir() else base.parent, PLOT_FILES, "dirs")
    for label, doc in docs:
        console.rule(label)
        print_report(doc, console)
        if not args.no_plots:
            base = Path(label)
            with damaged_results(base / "results.json" if base.is_dir() else base):
                written = write_all(doc, base if base.is_dir() else base.parent)
            for p in written:
                console.print(f"plot: {p}")
    if len(docs) > 1:
        console.print(comparison_table(docs))
    return 0
