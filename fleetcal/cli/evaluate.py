"""`fleetcal evaluate`: paired comparison of the learned calibrator with the classic ones."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_catalog import resolve
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.evaluation import evaluate, format_table


def register(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser("evaluate", help="paired comparison of rl with the classic methods")
    e.add_argument("--scenario", required=True, help="scenario YAML file or shipped scenario name")
    e.add_argument("--checkpoint", type=Path, help="policy file (default: the shipped one)")
    e.add_argument("--episodes", type=int, help="seeds (default: the scenario's episodes)")
    e.add_argument("--json", type=Path, help="also write the per-episode results here")
    e.set_defaults(func=_evaluate)


def _check(args: argparse.Namespace) -> Path:
    """Every input, before the first episode: the scenario, the checkpoint, the numbers."""
    if args.episodes is not None and args.episodes < 1:
        raise ConfigError(None, "--episodes", f"must be >= 1 (got {args.episodes})")
    scenario = resolve(args.scenario)
    load_scenario(scenario)
    if args.checkpoint is not None:
        from fleetcal.policies.policy_checkpoint import load_actor

        if not args.checkpoint.is_file():
            raise ConfigError(
                args.checkpoint, "--checkpoint", "file not found (train one with `fleetcal train`)"
            )
        try:
            load_actor(args.checkpoint)
        except ValueError as exc:  # the loader's own one-line reasons
            why = str(exc).removeprefix(f"{args.checkpoint}: ")
            raise ConfigError(
                args.checkpoint, "--checkpoint", f"not a usable policy checkpoint: {why}"
            ) from None
        except Exception as exc:  # torch's unpickling errors run to many lines
            first = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
            raise ConfigError(
                args.checkpoint,
                "--checkpoint",
                f"not a usable policy checkpoint (torch cannot load it: {first})",
            ) from None
    if args.json is not None and not args.json.parent.is_dir():
        raise ConfigError(args.json, "--json", "its folder does not exist")
    return scenario


def _evaluate(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    scenario = _check(args)
    report = evaluate(scenario, args.checkpoint, args.episodes)
    print(format_table(report))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0
