"""`fleetcal status`: the fleet table, one line per shard, from one fleet-wide zenoh query.

Exit 0 with the table; exit 1 with one line when nothing answers (no router or coordinator at
the endpoint, or no coordinator behind it), so scripts and probes can rely on the code.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def _run_status(args: argparse.Namespace) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import endpoint
    from fleetcal.fleet.shard_status import FleetUnreachableError, fleet_table, query_fleet

    connect = [endpoint(v, "--connect") for v in args.connect]
    if not 0 < args.timeout_s <= 60:
        raise ConfigError(None, "--timeout-s", f"must be in (0, 60] s, not {args.timeout_s}")
    try:
        rows = query_fleet(connect, args.timeout_s)
    except FleetUnreachableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    try:
        print(json.dumps(rows, indent=2) if args.json else fleet_table(rows))
        sys.stdout.flush()  # inside the try: a reader gone (`| head`) shows here, not at exit
    except BrokenPipeError:
        # the reader took what it wanted: exit quietly, with nothing left for the exit flush
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``status``: gather every shard's summary and print the fleet table."""
    p = subparsers.add_parser(
        "status",
        help="print the fleet table: every shard's robots, online, stale, queue",
        description="Query fleetcal/**/coordinator/status through a router or a coordinator "
        "and print one line per shard.",
    )
    p.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="a router or coordinator endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument("--timeout-s", type=float, default=3.0, help="wait for replies (default 3)")
    p.add_argument("--json", action="store_true", help="print the shard summaries as JSON")
    p.set_defaults(func=_run_status)
