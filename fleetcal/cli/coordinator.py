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
from pathlib import Path

# The config fields the command line can set, by the option that sets them.
_FLAGS = {f: "--" + f.replace("_", "-") for f in ("listen", "connect", "db", "site", "group")}
_FLAGS["http_port"] = "--http-port"


def _run_coordinator(args: argparse.Namespace) -> int:
    import yaml
    from pydantic import ValidationError

    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import endpoint
    from fleetcal.cells.validation import field_and_message, first_error
    from fleetcal.cells.yaml_source import load_yaml
    from fleetcal.fleet.config import ConfigShapeError, CoordinatorConfig, FileValueError
    from fleetcal.fleet.daemon import serve
    from fleetcal.fleet.store import JournalError

    for option, values in (("--listen", args.listen), ("--connect", args.connect)):
        for value in values or ():
            endpoint(value, option)
    doc = None  # the YAML's key lines, for the errors below
    if args.config is not None and Path(args.config).suffix.lower() != ".json":
        doc = load_yaml(args.config)  # a missing file or a YAML syntax error: one line

    def line(field: str) -> int | None:
        return doc.line_of(field) if doc is not None and field else None

    try:
        cfg = CoordinatorConfig.load(
            args.config,
            listen=args.listen,
            connect=args.connect,
            db=args.db,
            router=True if args.router else None,
            site=args.site,
            group=args.group,
            http_port=args.http_port,
        )
    except ValidationError as exc:  # one line naming the field, exit 2 (bad input)
        field, why = field_and_message(first_error(exc.errors()), schema_doc="docs/fleet.md")
        flag = _FLAGS.get(field.split(".")[0])
        if flag is not None and getattr(args, flag[2:].replace("-", "_"), None) is not None:
            raise ConfigError(None, flag, why) from None  # the value came from the command line
        raise ConfigError(args.config, field, why, line(field)) from None
    except FileValueError as exc:  # the file's own value, though a flag replaced it
        field, why = field_and_message(first_error(exc.errors), schema_doc="docs/fleet.md")
        raise ConfigError(args.config, field, why, line(field)) from None
    except ConfigShapeError as exc:
        raise ConfigError(args.config, "", str(exc)) from None
    except (OSError, ValueError, yaml.YAMLError) as exc:  # unreadable file, YAML/JSON syntax
        raise ConfigError(args.config, "", f"cannot read the config: {exc}") from None
    if cfg.http_port:
        # checked before zenoh starts: a failure after that would leave its threads running
        _check_http_port(cfg.http_port, ConfigError)
    try:
        return serve(cfg)
    except JournalError as exc:  # locked by another coordinator, or not a journal: untouched
        raise ConfigError(None, "--db", f"{exc.path}: {exc.message}") from None
    except Exception as exc:
        # zenoh raises its own ZError (this layer never imports zenoh): a listen endpoint taken
        # by another process, or one that cannot be bound at all
        if type(exc).__name__ != "ZError":
            raise
        text = " ".join(str(exc).split())
        why = "address already in use" if "already in use" in text else text[:160]
        raise ConfigError(
            None,
            "--listen",
            f"cannot listen on {', '.join(cfg.listen)}: {why} (another coordinator running? "
            "pick a free port with --listen tcp/127.0.0.1:PORT)",
        ) from None


def _check_http_port(port: int, error: type) -> None:
    """Bind as the status server will (SO_REUSEADDR): a port left in TIME-WAIT by the last run's
    connections is free, one with a live listener is not."""
    import socket

    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise error(
                None,
                "--http-port",
                f"cannot serve the status page on 127.0.0.1:{port}: {exc.strerror}; "
                "pick another port, or 0 to turn the page off",
            ) from None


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
        "--group",
        help="cell group: this coordinator is the shard fleetcal/SITE/GROUP/** (default: none)",
    )
    p.add_argument(
        "--http-port",
        type=int,
        metavar="N",
        help="port of /metrics and the status page on 127.0.0.1 (0: off; default 9464)",
    )
    p.set_defaults(func=_run_coordinator)


def main(argv: list[str] | None = None) -> int:
    from fleetcal.cli.standalone import run_standalone

    return run_standalone(register, argv)


if __name__ == "__main__":
    sys.exit(main())
