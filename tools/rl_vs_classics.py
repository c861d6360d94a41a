"""Paired comparison of the learned calibrator with the classics on scenario files: final
E_rms, E_T (time-averaged error), worst error after first reaching sub-mm, recovery after the
first disturbance, and the paired difference to the best classic on E_T with a bootstrap CI.

    python tools/rl_vs_classics.py scenarios/joint_fault.yaml --episodes 10 \
        --calibrators ekf,lm --checkpoint fleetcal/policies/checkpoints/calibration_policy.pt

Episodes count from 0 (training episodes start at 5,000,000). Every calibrator faces the same
worlds (common random numbers). Prints one table per scenario; --json writes everything.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from pydantic import ValidationError

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.metrics import SUB_MM, bootstrap_ci, disturbance_response
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.options import check_options


def _label(value: object) -> str:
    """An option value as a row name shows it: true/false, a number, a file's stem."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return f"{value:g}"
    return Path(str(value)).stem


def _classic(spec: str) -> CalibratorEntry:
    """`kind` or `kind:option=value[:option=value]` (values read as YAML), e.g.
    mhe_elastic:forget=0.07 or rl_bank:checkpoint=runs/train/bank_selector.pt."""
    kind, *opts = spec.split(":")
    options = {}
    for o in opts:
        key, _, value = o.partition("=")
        try:
            options[key] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ValueError(f"{spec!r}: the value of {key!r} is not YAML") from None
    name = kind + "".join(f"[{k} {_label(v)}]" for k, v in options.items())
    try:
        return CalibratorEntry(name=name, kind=kind, options=options)
    except ValidationError as exc:
        raise ValueError(f"{spec!r}: {exc.errors()[0]['msg']}") from None


def _entries(names: list[str], checkpoint: str | None, extra: list[str]) -> list[CalibratorEntry]:
    """The named calibrators and the policy rows; `rl` is always one of these (with
    --checkpoint), so naming it in --calibrators too does not run it twice."""
    out = [_classic(n) for n in names if n != "rl"]
    for i, path in enumerate([checkpoint, *extra]):
        opts = {"checkpoint": path} if path else {}
        out.append(
            CalibratorEntry(
                name="rl" if i == 0 else f"rl_{Path(path).stem}", kind="rl", options=opts
            )
        )
    return out


def metrics(trace: np.ndarray, events: list[tuple[int, int, str]]) -> dict[str, float]:
    t = trace[1:]
    below = np.flatnonzero(t < SUB_MM)
    worst = float(t[below[0] :].max()) if len(below) else float("nan")
    rec = float("nan")
    if events:
        start, end, label = events[0]
        r = disturbance_response(trace, start + 1, end + 1, label)
        rec = float(r.recovery_iterations) if r.recovery_iterations is not None else float(len(t))
    return {
        "final": float(t[-1]),
        "e_t": float(t.mean()),
        "worst_after_conv": worst,
        "recovery": rec,
    }


def run(path: Path, entries: list[CalibratorEntry], episodes: int) -> dict:
    loaded = load_scenario(path)
    events = CellSimulation(loaded, 0, None).schedule.events()
    rows: dict[str, dict[str, list[float]]] = {e.name: {} for e in entries}
    for ep in range(episodes):
        for e in entries:
            res = run_episode(loaded, e, ep, closing_scores=False)  # the traces only
            for a in range(len(res.robot_ids)):
                for k, v in metrics(res.trace_mm[a], events).items():
                    rows[e.name].setdefault(k, []).append(v)
    return {"scenario": loaded.scenario.name, "episodes": episodes, "rows": rows}


def table(rep: dict) -> str:
    rows = rep["rows"]
    classics = [n for n in rows if not n.startswith("rl")]
    best = min(classics, key=lambda n: np.mean(rows[n]["e_t"]))
    w = max(22, *(len(n) + 2 for n in rows))
    lines = [
        f"{rep['scenario']} ({rep['episodes']} episodes x arms); best classic on E_T: {best}",
        f"{'calibrator':<{w}}{'final mm':>10}{'E_T mm':>10}{'worst>conv':>12}{'recovery':>10}"
        f"{'E_T vs best [95% CI]':>30}",
    ]
    for n, r in rows.items():
        d = np.array(r["e_t"]) - np.array(rows[best]["e_t"])
        lo, hi = bootstrap_ci(d)
        rec = np.array(r["recovery"])
        rec_s = f"{np.nanmean(rec):.1f}" if np.isfinite(rec).any() else "-"
        lines.append(
            f"{n:<{w}}{np.mean(r['final']):>10.3f}{np.mean(r['e_t']):>10.3f}"
            f"{np.nanmax(r['worst_after_conv']):>12.3f}{rec_s:>10}"
            f"{f'{d.mean():+.3f} [{lo:+.3f}, {hi:+.3f}]':>30}"
        )
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--calibrators", default="ekf,lm")
    p.add_argument("--checkpoint", help="policy file (default: the shipped one)")
    p.add_argument("--also", default="", help="comma-separated further checkpoints (ablations)")
    p.add_argument("--json", type=Path)
    a = p.parse_args()
    try:  # every row's kind and options, before the first episode
        also = [x for x in a.also.split(",") if x]
        entries = _entries(a.calibrators.split(","), a.checkpoint, also)
        for e in entries:
            try:
                check_options(e.kind, dict(e.options))
            except ConfigError as exc:
                raise ValueError(f"{e.name}: {exc}") from None
    except ValueError as exc:
        print(f"error: --calibrators: {exc}", file=sys.stderr)
        return 2
    out = []
    for s in a.scenarios:
        t0 = time.perf_counter()
        rep = run(s, entries, a.episodes)
        print(table(rep))
        print(f"({time.perf_counter() - t0:.0f} s)\n", flush=True)
        out.append(rep)
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
