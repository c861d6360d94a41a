"""docs/benchmarks.md's scenario tables: run each scenario, write results.json and a markdown
table with the interpolation and extrapolation E_rms and the Cramér-Rao bound.

    python tools/benchmark_tables.py --episodes 50 --out runs/tables scenarios/<name>.yaml ...

Each scenario's table is written as soon as it finishes (tables.md grows), so a stopped run
keeps every finished scenario.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fleetcal.experiments.runner import RunRequest, run_scenario, write_results
from fleetcal.experiments.summary import Stat, summarize

CALIBRATORS = ["lm", "iterative_jacobian", "ekf", "lm_elastic", "mhe_elastic", "rl"]


def _ms(s: Stat, d: int = 3) -> str:
    return "-" if s.n == 0 else f"{s.mean:.{d}f} ± {s.std:.{d}f}"


def _m(s: Stat, d: int = 4) -> str:
    return "-" if s.n == 0 else f"{s.mean:.{d}f}"


def markdown(doc: dict) -> str:
    sc = doc["scenario"]
    head = (
        f"### {sc['name']} — {sc['episodes']} episodes x {sc['iterations']} iterations, "
        f"wall {doc['wall_time_s']:.0f} s ({doc['workers']} worker), "
        f"commit {str(doc.get('git_commit', '?'))[:7]}\n\n"
        "| calibrator | robot | initial mm | final mm | final 95% CI | CRB mm | final/CRB "
        "| extrap. mm | extrap. CRB mm | E_T mm | ISO AP mm |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for g in summarize(doc):
        ratio = "-" if g.crb.n == 0 or g.crb.mean <= 0 else f"{g.final.mean / g.crb.mean:.0f}"
        rows.append(
            f"| {g.calibrator} | {g.model} | {_ms(g.initial)} | {_ms(g.final)} "
            f"| [{g.final.lo:.3f}, {g.final.hi:.3f}] | {_m(g.crb)} | {ratio} "
            f"| {_ms(g.extrapolation)} | {_m(g.crb_extrapolation)} | {_m(g.e_t, 3)} "
            f"| {_m(g.iso_ap, 3)} |"
        )
    return head + "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", type=Path, nargs="+")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--calibrators", default=",".join(CALIBRATORS))
    ap.add_argument("--out", type=Path, default=Path("runs/tables"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    tables = args.out / "tables.md"
    tables.write_text("", encoding="utf-8")
    for path in args.scenarios:
        req = RunRequest(
            path,
            episodes=args.episodes,
            workers=args.workers,
            calibrators=args.calibrators.split(","),
        )
        doc = run_scenario(req)
        write_results(doc, args.out / doc["scenario"]["name"])
        text = markdown(doc)
        with tables.open("a", encoding="utf-8") as f:
            f.write(text + "\n")
        print(text, flush=True)
    (args.out / "done.json").write_text(json.dumps({"scenarios": len(args.scenarios)}))


if __name__ == "__main__":
    main()
