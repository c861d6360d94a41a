"""`fleetcal`: run | scenarios | report | bench | coordinator | router | status | factory | train
| train-bank | evaluate | tune | export | render.

Bad input (ConfigError) prints one clear line naming file, line and field and exits 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from rich.console import Console
from rich.markup import escape

from fleetcal.cells.errors import ConfigError
from fleetcal.cli.argv_errors import parse_command_line
from fleetcal.cli.interrupts import interrupted

EXIT_BAD_INPUT = 2
DESCRIPTION = (
    "Simulate work cells of self-calibrating robot arms, calibrate them, and run the fleet's "
    "coordinator. `fleetcal COMMAND --help` for each command."
)
# One module per command, in the order `fleetcal --help` lists them; each has `register`.
COMMANDS = (
    "fleetcal.cli.run",
    "fleetcal.cli.scenarios",
    "fleetcal.cli.report",
    "fleetcal.cli.bench",
    "fleetcal.cli.coordinator",
    "fleetcal.cli.router",
    "fleetcal.cli.status",
    "fleetcal.cli.train",
    "fleetcal.cli.train_bank",
    "fleetcal.cli.evaluate",
    "fleetcal.cli.tune",
    "fleetcal.cli.export",
    "fleetcal.cli.factory",
    "fleetcal.cli.render",
)

#: commands that parse and run without the rest of the CLI: a daemon or a status probe should
#: not wait seconds for torch, which other commands' options import
STANDALONE = {
    "coordinator": "fleetcal.cli.coordinator",
    "router": "fleetcal.cli.router",
    "status": "fleetcal.cli.status",
}


def build_parser() -> argparse.ArgumentParser:
    from fleetcal import __version__

    p = argparse.ArgumentParser(prog="fleetcal", description=DESCRIPTION)
    p.add_argument("--version", action="version", version=f"fleetcal {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for module in COMMANDS:
        importlib.import_module(module).register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in STANDALONE:
        from fleetcal.cli.standalone import run_standalone

        return run_standalone(importlib.import_module(STANDALONE[argv[0]]).register, argv)
    console = Console(stderr=True)
    args = parse_command_line(build_parser(), argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        # escape: a message's own brackets (fleetcal[ray], [a, b]) are text, not rich markup
        console.print(
            f"[bold red]error:[/] {escape(exc.describe())}", highlight=False, soft_wrap=True
        )
        return EXIT_BAD_INPUT
    except (KeyboardInterrupt, SystemError) as exc:
        if not interrupted(exc):
            raise
        console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
