"""`fleetcal evaluate`: paired comparison of the learned calibrator with the classic ones, on
one scenario (--scenario) or on the regime suite (--suite)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import at_least, output_file
from fleetcal.cli.engine_options import add_engine_options, engine_spec
from fleetcal.cli.path_args import path_arg
from fleetcal.cli.shipped_outputs import warn_replaced

SUITE_SEEDS = 50
SUITE_OUT = Path("runs/suite")


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def register(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser("evaluate", help="paired comparison of rl with the classic methods")
    what = e.add_mutually_exclusive_group(required=True)
    what.add_argument("--scenario", help="scenario YAML file or shipped scenario name")
    what.add_argument(
        "--suite",
        nargs="?",
        const="",
        metavar="DIR",
        help="the regime suite: every scenario in DIR (default: the shipped scenarios/suite)",
    )
    e.add_argument(
        "--checkpoint",
        type=path_arg,
        help="policy file of one rl row, in place of the scenario's rl rows (default: the "
        "scenario's rl rows as written, or the shipped policy where it has none)",
    )
    e.add_argument("--episodes", type=int, help="seeds (default: the scenario's episodes)")
    e.add_argument("--json", type=path_arg, help="also write the per-episode results here")
    e.add_argument(
        "--seeds", type=int, help=f"suite: paired seeds per scenario (default {SUITE_SEEDS})"
    )
    e.add_argument("--scenarios", type=_csv, help="suite: comma list of scenario file stems")
    add_engine_options(
        e, "worker processes, or the CPUs of a local Ray cluster (default: 1; Ray: all CPUs)"
    )
    e.add_argument("--out", type=path_arg, help=f"suite: output folder (default {SUITE_OUT})")
    e.add_argument("--resume", action="store_true", help="suite: keep rows already run in --out")
    e.add_argument("--no-rl", dest="rl", action="store_false", help="suite: classics only")
    e.set_defaults(func=_evaluate)


def _check_checkpoint(args: argparse.Namespace) -> None:
    if args.checkpoint is None:
        return
    from fleetcal.policies.checkpoint_check import unusable_reason

    why = unusable_reason("rl", args.checkpoint)
    if why is not None:
        raise ConfigError(args.checkpoint, "--checkpoint", why)


def _check(args: argparse.Namespace) -> Path:
    """Every input, before the first episode: the scenario, the checkpoint, the numbers."""
    from fleetcal.cells.scenario_catalog import resolve
    from fleetcal.cells.scenario_loader import load_scenario
    from fleetcal.experiments.runner import check_calibrators

    at_least(args.episodes, "--episodes")
    scenario = resolve(args.scenario)
    check_calibrators(load_scenario(scenario), None)  # kinds, option names and values
    _check_checkpoint(args)
    if args.json is not None and not args.json.parent.is_dir():
        raise ConfigError(args.json, "--json", "its folder does not exist")
    if args.json is not None and args.json.suffix.lower() != ".json":
        raise ConfigError(args.json, "--json", "writes JSON: give a file name ending in .json")
    if args.json is not None:
        replaces = args.json.is_file()
        output_file(args.json, "--json")
        if replaces:
            warn_replaced(args.json, "this evaluation replaces it")
    return scenario


def _refuse_other_mode(args: argparse.Namespace) -> None:
    """An option of the other mode would be ignored without a word: refuse it instead."""
    if args.suite is not None:
        other = {"--episodes": args.episodes is not None, "--json": args.json is not None}
        mode = "--scenario"
    else:
        other = {
            "--seeds": args.seeds is not None,
            "--scenarios": args.scenarios is not None,
            "--out": args.out is not None,
            "--resume": args.resume,
            "--no-rl": not args.rl,
        }
        mode = "--suite"
    for flag, given in other.items():
        if given:
            raise ConfigError(None, flag, f"applies to `evaluate {mode}` only")


def _evaluate_suite(args: argparse.Namespace) -> int:
    from fleetcal.experiments.suite import TABLE_FILE, SuiteRequest, evaluate_suite
    from fleetcal.experiments.suite_markdown import overview, verdict_table

    args.seeds = SUITE_SEEDS if args.seeds is None else args.seeds
    args.out = SUITE_OUT if args.out is None else args.out
    at_least(args.seeds, "--seeds")
    spec = engine_spec(args)
    if args.rl:
        _check_checkpoint(args)
    from fleetcal.cells.scenario_catalog import scenarios_dir

    req = SuiteRequest(
        suite_dir=Path(args.suite) if args.suite else scenarios_dir() / "suite",
        out_dir=args.out,
        seeds=args.seeds,
        scenarios=args.scenarios,
        include_rl=args.rl,
        checkpoint=args.checkpoint,
        workers=spec.workers,
        resume=args.resume,
        engine=spec.kind,
        address=spec.address,
    )
    t0 = time.perf_counter()
    summary = evaluate_suite(req)
    print(overview(summary))
    print()
    print(verdict_table(summary))
    print(f"table: {args.out / TABLE_FILE} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    _refuse_other_mode(args)
    if args.suite is not None:
        return _evaluate_suite(args)
    t0 = time.perf_counter()
    scenario = _check(args)
    spec = engine_spec(args)
    from fleetcal.cells.scenario_loader import load_scenario
    from fleetcal.experiments.evaluation import evaluate, format_table, replaced_rl_rows

    replaced = replaced_rl_rows(list(load_scenario(scenario).scenario.calibrators), args.checkpoint)
    if replaced:
        print(
            f"warning: --checkpoint replaces the scenario's rl row(s) {replaced} with one row "
            "'rl' on it (without --checkpoint they run on their own checkpoints)",
            file=sys.stderr,
        )
    report = evaluate(scenario, args.checkpoint, args.episodes, spec)
    print(format_table(report))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0
