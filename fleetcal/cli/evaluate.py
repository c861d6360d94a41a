"""`fleetcal evaluate`: paired comparison of the learned calibrator with the classic ones."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from fleetcal.experiments.evaluation import evaluate, format_table


def register(subparsers: argparse._SubParsersAction) -> None:
    e = subparsers.add_parser("evaluate", help="paired comparison of rl with the classic methods")
    e.add_argument("--scenario", type=Path, required=True)
    e.add_argument("--checkpoint", type=Path, help="policy file (default: the shipped one)")
    e.add_argument("--episodes", type=int, help="seeds (default: the scenario's episodes)")
    e.add_argument("--json", type=Path, help="also write the per-episode results here")
    e.set_defaults(func=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    report = evaluate(args.scenario, args.checkpoint, args.episodes)
    print(format_table(report))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0
