"""Unrecognised arguments reported by the command they were given to: argparse leaves them
to the top-level parser, whose usage line lists every command instead of that command's
options (`fleetcal run quickstart --seed 3` printed `usage: fleetcal [-h] ...`)."""

from __future__ import annotations

import argparse


def _command_parser(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.ArgumentParser:
    """The deepest (sub)command parser that argv names."""
    for token in argv:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if subs and token in subs[0].choices:
            parser = subs[0].choices[token]
    return parser


def parse_command_line(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    """parser.parse_args(argv), with an unknown argument reported by its own command."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        _command_parser(parser, argv).error(f"unrecognized arguments: {' '.join(extra)}")
    return args
