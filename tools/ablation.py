"""Per-effect ablation of the calibration floors: each unmodelled effect on alone.

For every robot's workspace-grid scenario, every calibrator and every variant (the classic
effects only, each unmodelled effect added alone, all of them) runs the same seeds, so the
rows are paired. Seeds run outermost and the JSON is rewritten after each one: a run stopped
early still holds complete, paired figures for the seeds it finished.

    python tools/ablation.py --seeds 50 --out runs/ablation
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.metrics import bootstrap_ci
from fleetcal.cells.option_values import at_least, output_dir
from fleetcal.cells.scenario_catalog import resolve
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario, with_overrides
from fleetcal.cells.scenario_schema import UNMODELLED, CalibratorEntry
from fleetcal.experiments.episode import run_episode

SCENARIOS = {"ur5": "workspace_grid_ur5", "irb120": "workspace_grid_irb120"}  # shipped names
CALIBRATORS = ("lm", "lm_elastic")
VARIANTS = ("classic only", *(f"+ {n}" for n in UNMODELLED), "all effects")


def variant(loaded: LoadedScenario, name: str) -> LoadedScenario:
    """The scenario with the unmodelled effects switched as the variant says."""
    eff = loaded.scenario.effects
    on = (
        set(UNMODELLED) if name == "all effects" else {name[2:]} if name.startswith("+ ") else set()
    )
    upd = {n: getattr(eff, n).model_copy(update={"enabled": n in on}) for n in UNMODELLED}
    return with_overrides(loaded, effects=eff.model_copy(update=upd))


def _job(robot: str, var: str, cal: str, seed: int) -> tuple[str, str, str, int, float]:
    loaded = variant(load_scenario(resolve(SCENARIOS[robot])), var)
    r = run_episode(loaded, CalibratorEntry(name=cal, kind=cal), seed)
    return robot, var, cal, seed, float(r.trace_mm[0, -1])


def _cell(v: np.ndarray) -> str:
    lo, hi = bootstrap_ci(v)
    return f"{v.mean():.3f} [{lo:.3f}, {hi:.3f}]"


def _delta(v: np.ndarray, base: np.ndarray) -> str:
    """Paired difference to the classic-only floor of the same seeds, mean [95 % CI]."""
    d = v - base[: len(v)]
    lo, hi = bootstrap_ci(d)
    return f"{d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]"


def table(finals: dict) -> str:
    lines = [
        "| robot | effects | LM final E_rms mm [95 % CI] | LM paired change mm "
        "| lm_elastic final E_rms mm [95 % CI] | lm_elastic paired change mm | seeds |",
        "|---|---|---|---|---|---|---|",
    ]
    for robot in SCENARIOS:
        for var in VARIANTS:
            cells, n = [], 0
            for cal in CALIBRATORS:
                v = np.asarray(finals.get(f"{robot}|{var}|{cal}", []), float)
                base = np.asarray(finals.get(f"{robot}|{VARIANTS[0]}|{cal}", []), float)
                n = min(len(v), len(base)) if var != VARIANTS[0] else len(v)
                if n == 0:
                    cells += ["-", "-"]
                    continue
                v = v[:n]
                cells += [_cell(v), "-" if var == VARIANTS[0] else _delta(v, base)]
            lines.append(f"| {robot} | {var} | {' | '.join(cells)} | {n} |")
    return "\n".join(lines)


def _saved_finals(path: Path) -> dict:
    """The finals of an ablation.json this tool wrote."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))["final_mm"]
    except OSError as exc:
        raise ConfigError(path, "--table-from", f"cannot read: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError):
        raise ConfigError(path, "--table-from", "not an ablation.json of this tool") from None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("runs/ablation"))
    ap.add_argument("--table-from", type=Path, help="print the table of a saved ablation.json")
    args = ap.parse_args()
    try:  # bad input is one line, before the first episode
        if args.table_from is not None:
            print(table(_saved_finals(args.table_from)))
            return 0
        at_least(args.seeds, "--seeds")
        at_least(args.workers, "--workers")
        output_dir(args.out, "--out")
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finals: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    jobs = [(r, v, c) for r in SCENARIOS for v in VARIANTS for c in CALIBRATORS]
    pool = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    for seed in range(args.seeds):
        if pool is None:
            done = [_job(r, v, c, seed) for r, v, c in jobs]
        else:
            done = list(pool.map(_job, *zip(*[(r, v, c, seed) for r, v, c in jobs], strict=True)))
        for robot, var, cal, _, e in done:
            finals.setdefault(f"{robot}|{var}|{cal}", []).append(e)
        doc = {"seeds_done": seed + 1, "wall_s": time.perf_counter() - t0, "final_mm": finals}
        (args.out / "ablation.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")
        (args.out / "ablation.md").write_text(table(finals) + "\n", encoding="utf-8")
        print(f"seed {seed + 1}/{args.seeds} done, {time.perf_counter() - t0:.0f} s", flush=True)
    if pool is not None:
        pool.shutdown()
    print(table(finals))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
