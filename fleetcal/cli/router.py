"""`fleetcal router`: a zenoh router that joins the processes and sites of a sharded fleet.

Only parses and checks the options; the router itself is fleetcal.fleet.router.
"""

from __future__ import annotations

import argparse
import sys


def _run_router(args: argparse.Namespace) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import endpoint
    from fleetcal.fleet.config import is_loopback
    from fleetcal.fleet.router import serve_router

    listen = [endpoint(v, "--listen") for v in args.listen]
    connect = [endpoint(v, "--connect") for v in args.connect or ()]
    exposed = [e for e in listen if not is_loopback(e)]
    if exposed:
        raise ConfigError(
            None,
            "--listen",
            f"{', '.join(exposed)} is not loopback: the router has no authentication of its "
            "own, so it listens on 127.0.0.1 only",
        )
    if args.max_sessions < 1:
        raise ConfigError(None, "--max-sessions", f"must be at least 1, not {args.max_sessions}")
    try:
        return serve_router(listen, connect, args.max_sessions)
    except Exception as exc:
        if type(exc).__name__ != "ZError":  # zenoh's error: the port is taken, for example
            raise
        text = " ".join(str(exc).split())
        why = "address already in use" if "already in use" in text else text[:160]
        where = ", ".join(listen)
        raise ConfigError(None, "--listen", f"cannot listen on {where}: {why}") from None


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``router``: a zenoh router (router mode, multicast scouting off) until SIGTERM."""
    from fleetcal.fleet.router import MAX_SESSIONS

    p = subparsers.add_parser(
        "router",
        help="run a zenoh router that joins the shards of a fleet",
        description="Run a zenoh session in router mode until SIGINT/SIGTERM: robots and "
        "coordinators connect to it, routers connect to each other.",
    )
    p.add_argument(
        "--listen",
        action="append",
        required=True,
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="another router to connect to (repeatable)",
    )
    p.add_argument(
        "--max-sessions",
        type=int,
        default=MAX_SESSIONS,
        metavar="N",
        help=f"sessions the router accepts (zenoh's default is 1000; here {MAX_SESSIONS})",
    )
    p.set_defaults(func=_run_router)


def main(argv: list[str] | None = None) -> int:
    from fleetcal.cli.standalone import run_standalone

    return run_standalone(register, argv)


if __name__ == "__main__":
    sys.exit(main())
