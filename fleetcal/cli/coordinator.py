"""`fleetcal coordinator`: the long-running fleet coordinator daemon.

The main ``fleetcal`` parser calls :func:`register`; ``python -m fleetcal.cli.coordinator``
gives the same command without the rest of the CLI (it imports nothing but the fleet).
"""

from __future__ import annotations

import os

# Small linear solves only: a BLAS thread pool just fights the zenoh threads on few cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys


def _run_coordinator(args: argparse.Namespace) -> int:
    from fleetcal.fleet.config import CoordinatorConfig
    from fleetcal.fleet.daemon import serve

    cfg = CoordinatorConfig.load(
        args.config,
        listen=args.listen,
        connect=args.connect,
        db=args.db,
        router=True if args.router else None,
        site=args.site,
        http_port=args.http_port,
    )
    return serve(cfg)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``coordinator``: the long-running fleet coordinator daemon."""
    p = subparsers.add_parser(
        "coordinator",
        help="run the fleet coordinator daemon (zenoh + SQLite journal)",
        description="Run the fleet coordinator until SIGINT/SIGTERM. Command-line options "
        "override the config file.",
    )
    p.add_argument("--config", metavar="FILE", help="YAML or JSON coordinator config")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="zenoh listen endpoint (repeatable; default tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. a router (repeatable)",
    )
    p.add_argument("--db", metavar="PATH", help="SQLite journal (default fleetcal-coordinator.db)")
    p.add_argument("--router", action="store_true", help="run the zenoh session in router mode")
    p.add_argument("--site", help="site name in the key expressions (default 'site')")
    p.add_argument(
        "--http-port",
        type=int,
        metavar="N",
        help="port of /metrics and the status page on 127.0.0.1 (0: off; default 9464)",
    )
    p.set_defaults(func=_run_coordinator)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fleetcal")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
