"""`fleetcal train` and `fleetcal evaluate`: train the RL policy, then compare it, paired, with
the classic calibrators on the same seeds.

evaluate runs every calibrator of the scenario plus `rl` (the given or shipped checkpoint) on
episodes 0..N-1; every calibrator of an episode faces the same world (common random numbers).
An episode whose world cannot be built (a pose region out of reach) is skipped for all of
them and reported, so the comparison stays paired.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.metrics import SUB_MM, bootstrap_ci, iterations_to
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry


def register(subparsers: argparse._SubParsersAction) -> None:
    t = subparsers.add_parser("train", help="train the RL calibration policy (rsl-rl PPO)")
    t.add_argument("--scenario", type=Path, help="training scenario (default: the shipped one)")
    t.add_argument("--iterations", type=int, help="PPO iterations (default: train_config.yaml)")
    t.add_argument("--cells", type=int, help="parallel cells (default: train_config.yaml)")
    t.add_argument("--out", type=Path, help="checkpoint path (default: the shipped checkpoint)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--config", type=Path, help="training config YAML (rsl-rl runner format)")
    t.set_defaults(func=_train)
    e = subparsers.add_parser("evaluate", help="paired comparison of rl with the classic methods")
    what = e.add_mutually_exclusive_group(required=True)
    what.add_argument("--scenario", type=Path)
    what.add_argument(
        "--suite",
        type=Path,
        nargs="?",
        const=Path("scenarios/suite"),
        metavar="DIR",
        help="the regime suite: every scenario in DIR (default scenarios/suite), every row",
    )
    e.add_argument("--checkpoint", type=Path, help="policy file (default: the shipped one)")
    e.add_argument("--episodes", type=int, help="seeds (default: the scenario's episodes)")
    e.add_argument("--json", type=Path, help="also write the per-episode results here")
    e.add_argument("--seeds", type=int, default=50, help="suite: paired seeds per scenario")
    e.add_argument("--scenarios", type=_csv, help="suite: comma list of scenario file stems")
    e.add_argument("--workers", type=int, default=1, help="suite: worker processes")
    e.add_argument("--out", type=Path, default=Path("runs/suite"), help="suite: output folder")
    e.add_argument("--resume", action="store_true", help="suite: keep rows already run in --out")
    e.add_argument("--no-rl", dest="rl", action="store_false", help="suite: classics only")
    e.set_defaults(func=_evaluate)


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def _train(args: argparse.Namespace) -> int:
    from fleetcal.policies.training import train

    res = train(args.scenario, args.iterations, args.cells, args.out, args.seed, args.config)
    print(f"trained in {res.wall_s:.0f} s; final mean episode return {res.final_reward:.3f}")
    print(f"checkpoint: {res.checkpoint}")
    return 0


def calibrator_entries(
    scenario_entries: list[CalibratorEntry], checkpoint: Path | None
) -> list[CalibratorEntry]:
    """The scenario's non-RL calibrators, then one `rl` entry on the chosen checkpoint."""
    entries = [c for c in scenario_entries if c.kind != "rl"]
    opts = {"checkpoint": str(checkpoint)} if checkpoint else {}
    return [*entries, CalibratorEntry(name="rl", kind="rl", options=opts)]


def evaluate(scenario: Path, checkpoint: Path | None = None, episodes: int | None = None) -> dict:
    """Per calibrator and robot: final E_rms, iterations to sub-mm, update time, per episode."""
    from fleetcal.fleet.episode import run_episode

    loaded = load_scenario(scenario)
    n = episodes or loaded.scenario.episodes
    entries = calibrator_entries(list(loaded.scenario.calibrators), checkpoint)
    rows: dict[str, dict[str, dict[str, list]]] = {c.name: {} for c in entries}
    skipped: list[int] = []
    for ep in range(n):
        try:
            results = [run_episode(loaded, c, ep) for c in entries]
        except ConfigError:
            skipped.append(ep)
            continue
        for c, res in zip(entries, results, strict=True):
            for a, rid in enumerate(res.robot_ids):
                r = rows[c.name].setdefault(
                    rid, {"episode": [], "final": [], "sub_mm": [], "ms": []}
                )
                r["episode"].append(ep)
                r["final"].append(float(res.trace_mm[a, -1]))
                r["sub_mm"].append(iterations_to(res.trace_mm[a], SUB_MM))
                r["ms"].append(float(np.mean(res.update_ms[a])))
    return {"scenario": loaded.scenario.name, "episodes": n, "skipped": skipped, "results": rows}


def format_table(report: dict) -> str:
    """One line per calibrator and robot; the paired difference is against rl per episode."""
    lines = [
        f"scenario {report['scenario']}: {report['episodes']} episodes"
        + (f", skipped (world not buildable) {report['skipped']}" if report["skipped"] else ""),
        f"{'calibrator':<20}{'robot':<10}{'final E_rms mm':>22}{'95% CI':>18}"
        f"{'it. to sub-mm':>15}{'vs rl mm':>11}{'update ms':>11}",
    ]
    rl = report["results"].get("rl", {})
    for name, robots in report["results"].items():
        for rid, r in robots.items():
            f = np.array(r["final"])
            lo, hi = bootstrap_ci(f)
            reached = [s for s in r["sub_mm"] if s is not None]
            sub = f"{np.median(reached):.0f} ({len(reached)}/{len(f)})" if reached else "never"
            diff = ""
            if name != "rl" and rid in rl:
                diff = f"{np.mean(f - np.array(rl[rid]['final'])):+.3f}"
            lines.append(
                f"{name:<20}{rid:<10}{f.mean():>13.3f} ± {f.std(ddof=1) if len(f) > 1 else 0:.3f}"
                f"{f'[{lo:.3f}, {hi:.3f}]':>18}{sub:>15}{diff:>11}{np.mean(r['ms']):>11.2f}"
            )
    lines.append("vs rl: mean paired (calibrator - rl) final E_rms; > 0 means rl is better")
    return "\n".join(lines)


def _evaluate_suite(args: argparse.Namespace) -> int:
    from fleetcal.experiments.suite import TABLE_FILE, SuiteRequest, evaluate_suite
    from fleetcal.experiments.suite_markdown import overview, verdict_table

    if args.seeds < 1:
        raise ConfigError(None, "--seeds", f"expected a positive count, got {args.seeds}")
    req = SuiteRequest(
        suite_dir=args.suite,
        out_dir=args.out,
        seeds=args.seeds,
        scenarios=args.scenarios,
        include_rl=args.rl,
        checkpoint=args.checkpoint,
        workers=args.workers,
        resume=args.resume,
    )
    t0 = time.perf_counter()
    summary = evaluate_suite(req)
    print(overview(summary))
    print()
    print(verdict_table(summary))
    print(f"table: {args.out / TABLE_FILE} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    if args.suite is not None:
        return _evaluate_suite(args)
    t0 = time.perf_counter()
    report = evaluate(args.scenario, args.checkpoint, args.episodes)
    print(format_table(report))
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0
