"""Every option of every subcommand says what it does in --help."""

import argparse

from fleetcal.cli.main import build_parser


def _parsers(p: argparse.ArgumentParser, name: str = "fleetcal"):
    yield name, p
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def test_every_option_has_help():
    bare = []
    seen = 0
    for name, p in _parsers(build_parser()):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction | argparse._HelpAction):
                continue
            seen += 1
            if not action.help or action.help == argparse.SUPPRESS:
                bare.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert seen > 40
    assert not bare, f"options without help: {bare}"


def test_every_subcommand_has_help():
    subs = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    listed = {c.dest for c in subs[0]._choices_actions}
    assert listed == set(subs[0].choices), "a subcommand without a help line"


def test_building_the_parser_imports_no_torch():
    """Every command pays for the parser: torch and rsl-rl (seconds on a loaded machine) are
    imported only by the commands that use them."""
    import subprocess
    import sys

    code = (
        "import sys; from fleetcal.cli.main import build_parser; build_parser(); "
        "print(sorted(m for m in ('torch', 'rsl_rl', 'ray') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
