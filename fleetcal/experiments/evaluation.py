"""Paired evaluation of the learned calibrator against the classic ones.

Every calibrator of the scenario plus `rl` (the given or shipped checkpoint) runs on episodes
0..N-1; every calibrator of an episode faces the same world (common random numbers). An episode
whose world cannot be built (a pose region out of reach) is skipped for all of them and
reported, so the comparison stays paired. Episodes (all calibrators of one seed) are jobs of an
engine (experiments/engine.py): the numbers do not depend on which.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fleetcal.cells.errors import UnbuildableWorldError
from fleetcal.cells.metrics import SUB_MM, bootstrap_ci, ci_text, iterations_to
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.engine import EngineSpec, open_engine
from fleetcal.experiments.summary import row_labels


def calibrator_entries(
    scenario_entries: list[CalibratorEntry], checkpoint: Path | None
) -> list[CalibratorEntry]:
    """The rows to evaluate. With a checkpoint: the scenario's non-RL calibrators, then one
    `rl` row on it (it replaces the scenario's own rl rows: replaced_rl_rows says which).
    Without: the scenario's rows as written, its rl rows on their own checkpoints, and an
    `rl` row on the shipped policy only where the scenario has none."""
    if checkpoint is None and any(c.kind == "rl" for c in scenario_entries):
        return list(scenario_entries)
    entries = [c for c in scenario_entries if c.kind != "rl"]
    opts = {"checkpoint": str(checkpoint)} if checkpoint else {}
    return [*entries, CalibratorEntry(name="rl", kind="rl", options=opts)]


def replaced_rl_rows(scenario_entries: list[CalibratorEntry], checkpoint: Path | None) -> list:
    """The scenario's rl rows that --checkpoint replaces (said before the run)."""
    return [c.name for c in scenario_entries if c.kind == "rl"] if checkpoint else []


def reference_row(entries: list[CalibratorEntry]) -> str:
    """The row the paired difference is against: the first learned one."""
    return next(c.name for c in entries if c.kind == "rl")


def _paired_episode(scenario: str, entries: list[dict], episode: int) -> list | None:
    """Every calibrator on one world; None when the world cannot be built."""
    from fleetcal.experiments.episode import run_episode
    from fleetcal.experiments.kernel_warmup import warm_up
    from fleetcal.experiments.recorded_world import RecordedWorld

    loaded = load_scenario(scenario)
    try:  # simulated once: every calibrator reads the same recording
        world = RecordedWorld(loaded, episode)
    except UnbuildableWorldError:  # skipped for all; a bad input stops the run
        return None
    rows = [CalibratorEntry(**c) for c in entries]
    warm_up(loaded, rows, episode)  # once per process: no update time counts compilation
    return [run_episode(loaded, row, episode, world=world) for row in rows]


def evaluate(
    scenario: Path,
    checkpoint: Path | None = None,
    episodes: int | None = None,
    engine: EngineSpec | None = None,
) -> dict:
    """Per calibrator and robot: final E_rms, iterations to sub-mm, update time, per episode."""
    loaded = load_scenario(scenario)
    n = episodes or loaded.scenario.episodes
    entries = calibrator_entries(list(loaded.scenario.calibrators), checkpoint)
    rows: dict[str, dict[str, dict[str, list]]] = {c.name: {} for c in entries}
    skipped: list[int] = []
    path = str(Path(scenario).resolve())  # a Ray worker need not share our cwd
    jobs = [(path, [c.model_dump() for c in entries], ep) for ep in range(n)]
    with open_engine(engine or EngineSpec()) as eng:
        for ep, results in eng.imap(_paired_episode, jobs, ordered=True):
            if results is None:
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
    return {
        "scenario": loaded.scenario.name,
        "episodes": n,
        "skipped": skipped,
        "reference": reference_row(entries),
        "results": rows,
        # arm id -> model, as run's records name it (a robot file's own name, not its path)
        "models": dict(zip(loaded.robot_ids, (r.name for r in loaded.robots), strict=True)),
    }


def format_table(report: dict) -> str:
    """One line per calibrator and robot; the paired difference is against the reference
    (learned) row per episode."""
    ref = report.get("reference", "rl")
    vs = f"vs {ref} mm"
    # The rows' robot as `fleetcal run` labels it: the model, or "arm (model)" (row_labels).
    labels = row_labels(report.get("models", {}))
    ids = {rid for robots in report["results"].values() for rid in robots}
    width = max([10] + [len(labels.get(rid, rid)) + 2 for rid in ids])
    lines = [
        f"scenario {report['scenario']}: {report['episodes']} episodes"
        + (f", skipped (world not buildable) {report['skipped']}" if report["skipped"] else ""),
        f"{'calibrator':<20}{'robot':<{width}}{'final E_rms mm':>22}{'95% CI':>18}"
        f"{'it. to sub-mm':>15}{vs:>{max(11, len(vs) + 1)}}{'update ms':>11}",
    ]
    rl = report["results"].get(ref, {})
    for name, robots in report["results"].items():
        for rid, r in robots.items():
            f = np.array(r["final"])
            lo, hi = bootstrap_ci(f)
            reached = [s for s in r["sub_mm"] if s is not None]
            sub = f"{np.median(reached):.0f} ({len(reached)}/{len(f)})" if reached else "never"
            diff = ""
            if name != ref and rid in rl:
                diff = f"{np.mean(f - np.array(rl[rid]['final'])):+.3f}"
            label, sd = labels.get(rid, rid), f.std(ddof=1) if len(f) > 1 else 0
            lines.append(
                f"{name:<20}{label:<{width}}{f.mean():>13.3f} ± {sd:.3f}"
                f"{ci_text(lo, hi, len(f)):>18}{sub:>15}{diff:>{max(11, len(vs) + 1)}}"
                f"{np.mean(r['ms']):>11.2f}"
            )
    lines.append(
        f"vs {ref}: mean paired (calibrator - {ref}) final E_rms; > 0 means {ref} is better"
    )
    return "\n".join(lines)
