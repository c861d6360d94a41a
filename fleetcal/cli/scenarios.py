"""`fleetcal scenarios`: list the shipped scenarios, or copy one out to edit it."""

from __future__ import annotations

import argparse
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_catalog import copy_out, shipped
from fleetcal.cli.path_args import path_arg


def register(subparsers: argparse._SubParsersAction) -> None:
    s = subparsers.add_parser(
        "scenarios",
        help="list the shipped scenarios (name and description); --copy NAME copies one out",
        description="Without options: every shipped scenario with a one-line description. "
        "`fleetcal run NAME` runs one by name.",
    )
    s.add_argument(
        "--copy",
        metavar="NAME",
        help="copy this shipped scenario (and the robot or factory files it uses) to edit it",
    )
    s.add_argument(
        "--to",
        type=path_arg,
        default=None,
        metavar="DIR",
        help="folder to copy into (default: the current directory)",
    )
    s.set_defaults(func=_scenarios)


def _scenarios(args: argparse.Namespace) -> int:
    if args.to is not None and not args.copy:
        raise ConfigError(None, "--to", "only means something with --copy NAME")
    if args.copy:
        written = copy_out(args.copy, Path(".") if args.to is None else args.to)
        for p in written:
            print(f"copied: {p}")
        command = "factory" if any(p.name.endswith(".factory.yml") for p in written) else "run"
        print(f"edit it, then: fleetcal {command} {written[0]}")
        return 0
    items = shipped()
    width = max(len(s.name) for s in items)
    for s in items:
        print(f"{s.name:<{width}}  {s.description}")
    print(f"\n{len(items)} scenarios in {items[0].path.parent}; run one: fleetcal run NAME")
    return 0
