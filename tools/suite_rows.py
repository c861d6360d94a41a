"""A few rows on the regime suite's seeds, without the whole grid: a new classic or checkpoint
measured against rows whose full-suite figures are already on record.

    python tools/suite_rows.py --rows mhe_elastic,mhe_fading,rl --seeds 10 --workers 2 \
        --out runs/suite_rows

A row is a kind, or `name=kind:option=value[:option=value]` (values read as YAML), e.g.
`candidate=rl:checkpoint=runs/train/x.pt` or `fade07=mhe_elastic:forget=0.07`.

Each (scenario, seed) job is `fleetcal evaluate --suite`'s own (experiments/suite.run_seed:
the same worlds, episodes 900000 + i), scored with the suite's metrics; records go to
OUT/episodes.jsonl in the suite's format. Prints per scenario the mean final E_rms, E_T,
worst error after first convergence and recovery of each row, the paired E_T ratio of
every row to the first, and the geometric mean of those ratios over the scenarios.
`--validation` runs episodes 0..seeds-1 instead, the validation episodes a candidate is
chosen on (never a suite seed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import yaml

from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.engine import EngineSpec, open_engine
from fleetcal.experiments.provenance import git_commit
from fleetcal.experiments.suite import row_identity, run_seed, suite_files
from fleetcal.experiments.suite_metrics import paired_ratio
from fleetcal.experiments.suite_report import score_row

SUITE = Path(__file__).resolve().parents[1] / "scenarios" / "suite"


def table(records: list[dict], rows: list[str]) -> list[str]:
    by_file: dict[str, list[dict]] = {}
    for r in records:
        if not r["skipped"]:
            by_file.setdefault(r["file"], []).append(r)
    head = f"{'scenario':<26}{'row':<14}{'final':>8}{'E_T':>8}{'worst':>8}{'recov':>7}"
    lines = [f"{head}  E_T / {rows[0]} [95 % CI]"]
    logs: dict[str, list[float]] = {row: [] for row in rows}
    for f in sorted(by_file):
        recs = by_file[f]
        s = {row: [score_row(r, row) for r in recs] for row in rows}
        base = [x.e_t_mm for x in s[rows[0]]]
        for row in rows:
            e_t = [x.e_t_mm for x in s[row]]
            rec = [x.recovery_iterations for x in s[row] if x.recovery_iterations is not None]
            ratio = paired_ratio(e_t, base)
            lo, hi = ratio["ci95"]
            logs[row].append(float(np.log(ratio["ratio"])))
            final = np.mean([x.final_mm for x in s[row]])
            worst = np.nanmax([x.worst_after_convergence_mm for x in s[row]])
            recovery = np.mean(rec) if rec else float("nan")
            lines.append(
                f"{f:<26}{row:<14}{final:>8.3f}{np.mean(e_t):>8.3f}{worst:>8.3f}{recovery:>7.1f}"
                f"  {ratio['ratio']:.3f} [{lo:.3f}, {hi:.3f}]"
            )
    overall = ", ".join(f"{row} {np.exp(np.mean(v)):.4f}" for row, v in logs.items())
    lines.append(f"all scenarios, geometric mean of the ratios: {overall}")
    return lines


def row_entry(spec: str) -> CalibratorEntry:
    """A --rows item as a calibrator entry (module docstring)."""
    name, _, rest = spec.partition("=") if "=" in spec.split(":")[0] else ("", "", spec)
    kind, *opts = rest.split(":")
    options = {}
    for o in opts:
        key, sep, value = o.partition("=")
        if not sep:
            raise SystemExit(f"--rows {spec!r}: expected option=value, got {o!r}")
        options[key] = yaml.safe_load(value)
    return CalibratorEntry(name=name or kind, kind=kind, options=options)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", required=True, help="comma-separated calibrator kinds")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument(
        "--scenarios", default="", help="comma-separated suite file stems (default: all)"
    )
    p.add_argument(
        "--validation",
        action="store_true",
        help="episodes 0..seeds-1 (the validation episodes) instead of the held-out suite seeds",
    )
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/suite_rows"))
    a = p.parse_args()
    entries = [row_entry(r) for r in a.rows.split(",") if r]
    rows = [e.name for e in entries]
    idents = [row_identity(e) for e in entries]
    files = [f.resolve() for f in suite_files(SUITE, [s for s in a.scenarios.split(",") if s])]
    commit = git_commit()
    jobs = [(f, entries, idents, i, commit, a.validation) for i in range(a.seeds) for f in files]
    a.out.mkdir(parents=True, exist_ok=True)
    records = []
    with (
        open(a.out / "episodes.jsonl", "w") as fh,
        open_engine(EngineSpec("local", a.workers, None)) as engine,
    ):
        for n, (_, rec) in enumerate(engine.imap(run_seed, jobs, ordered=True), 1):
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            records.append(rec)
            print(f"[{n}/{len(jobs)}] {rec['file']} seed {rec['seed_index']}", flush=True)
    text = "\n".join(table(records, rows))
    print(text)
    (a.out / "table.txt").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
