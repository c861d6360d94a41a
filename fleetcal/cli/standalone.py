"""Run one command module on its own (``python -m fleetcal.cli.<command>``).

Only argparse is imported here, so a standalone command (the coordinator daemon, the factory
comparison) loads nothing but what it drives; bad input is one line and exit 2, as in main.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from fleetcal.cli.argv_errors import parse_command_line


def run_standalone(
    register: Callable[[argparse._SubParsersAction], None], argv: list[str] | None = None
) -> int:
    parser = argparse.ArgumentParser(prog="fleetcal")
    register(parser.add_subparsers(dest="command", required=True))
    args = parse_command_line(parser, sys.argv[1:] if argv is None else argv)
    from fleetcal.cells.errors import ConfigError

    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"error: {exc.describe()}", file=sys.stderr)
        return 2
