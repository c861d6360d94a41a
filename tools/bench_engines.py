"""Wall time of a regime-suite sweep on the local process pool vs Ray tasks, in one run, with
the overhead per task; the figures of docs/benchmarks.md ("Sweeps: local processes vs Ray").

Both engines run the same jobs (scenario x seed, every row) with the same worker count; the
run checks that they computed the same traces. Overhead per task = (wall x workers - the
jobs' own wall time) / jobs: what an engine adds per job (start-up, pickling, scheduling, an
idle worker at the end), counted as lost worker time. No-op tasks give the bare per-task cost.

    python tools/bench_engines.py --seeds 1 --workers 2 --order ray,local --out runs/bench_engines
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

from fleetcal.cells.scenario_catalog import scenarios_dir
from fleetcal.experiments.engine import EngineSpec, open_engine
from fleetcal.experiments.provenance import git_commit, stamp
from fleetcal.experiments.suite import SuiteRequest, read_records, run_suite, suite_files

NOOP_TASKS = 500


def _noop(i: int) -> int:
    return i


def _sweep(engine: str, args: argparse.Namespace) -> dict:
    req = SuiteRequest(
        scenarios_dir() / "suite",
        args.out / engine,
        seeds=args.seeds,
        scenarios=args.scenarios,
        include_rl=not args.no_rl,
        workers=args.workers,
        engine=engine,
    )
    t0 = time.perf_counter()
    recs = read_records(run_suite(req, log=lambda _: None))
    wall = time.perf_counter() - t0
    work = sum(
        rec.get("world_s", 0.0) + sum(r["wall_s"] for r in rec["rows"].values())
        for rec in recs.values()
    )
    traces = {f"{k[0]}/{k[1]}": {n: r["trace_mm"] for n, r in rec["rows"].items()}
              for k, rec in recs.items()}  # fmt: skip
    jobs = len(recs)
    return {
        "engine": engine,
        "jobs": jobs,
        "episodes": sum(len(rec["rows"]) for rec in recs.values()),
        "wall_s": wall,
        "work_s": work,
        "overhead_per_task_s": (wall * args.workers - work) / jobs,
        "traces": traces,
    }


def _noop_cost(engine: str, workers: int) -> dict:
    """Seconds per no-op task once the engine is up, and the start-up it took."""
    t0 = time.perf_counter()
    with open_engine(EngineSpec(engine, workers)) as eng:
        up = time.perf_counter() - t0
        list(eng.imap(_noop, [(i,) for i in range(workers * 4)]))  # workers started
        t1 = time.perf_counter()
        list(eng.imap(_noop, [(i,) for i in range(NOOP_TASKS)]))
        per = (time.perf_counter() - t1) / NOOP_TASKS
        rss = _cluster_rss_mb() if engine == "ray" else None
    return {"startup_s": up, "noop_task_ms": per * 1e3, "cluster_rss_mb": rss}


def _cluster_rss_mb() -> float:
    import psutil

    kids = psutil.Process().children(recursive=True)
    return sum(k.memory_info().rss for k in kids) / 2**20


def _ray_import() -> dict:
    """Import time and the resident memory it adds (RSS now, not ru_maxrss: Linux carries the
    parent's peak across fork and exec)."""
    code = (
        "import time, psutil; p = psutil.Process(); r0 = p.memory_info().rss; "
        "t = time.perf_counter(); import ray; "
        "print(time.perf_counter() - t, p.memory_info().rss - r0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    secs, rss = out.stdout.split()
    return {"import_s": float(secs), "import_rss_mb": int(rss) / 2**20}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scenarios", type=lambda s: s.split(","), help="suite file stems")
    p.add_argument("--no-rl", action="store_true", help="classic rows only")
    p.add_argument("--out", type=Path, default=Path("runs/bench_engines"))
    p.add_argument(
        "--order", default="local,ray", help="engines in the order they run (load drifts)"
    )
    args = p.parse_args()
    files = suite_files(scenarios_dir() / "suite", args.scenarios)
    commit = git_commit()
    order = args.order.split(",")
    if sorted(order) != ["local", "ray"]:
        p.error("--order: expected local,ray or ray,local")
    sweeps = sorted((_sweep(e, args) for e in order), key=lambda s: s["engine"])
    same = sweeps[0].pop("traces") == sweeps[1].pop("traces")
    noop = {e: _noop_cost(e, args.workers) for e in ("local", "ray")}
    doc = {
        "commit": commit,
        "seeds": args.seeds,
        "scenarios": len(files),
        "workers": args.workers,
        "rl": not args.no_rl,
        "order": order,
        "identical_traces": same,
        "sweeps": sweeps,
        "noop": noop,
        "ray_import": _ray_import(),
        "driver_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        **stamp(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "engines.json").write_text(json.dumps(doc, indent=1))
    rl = "on" if doc["rl"] else "off"
    print(f"commit {commit}: {len(files)} scenarios x {args.seeds} seeds, {args.workers} workers,"
          f" rl {rl}, order {args.order}; identical traces: {same}")  # fmt: skip
    print("| engine | jobs | episodes | wall s | jobs' own s | overhead per task s | "
          "start-up s | no-op task ms |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for s in sweeps:
        n = noop[s["engine"]]
        print(f"| {s['engine']} | {s['jobs']} | {s['episodes']} | {s['wall_s']:.0f} | "
              f"{s['work_s']:.0f} | {s['overhead_per_task_s']:.2f} | {n['startup_s']:.2f} | "
              f"{n['noop_task_ms']:.2f} |")  # fmt: skip
    r = doc["ray_import"]
    print(f"ray import {r['import_s']:.2f} s, +{r['import_rss_mb']:.0f} MB RSS; local cluster "
          f"processes {noop['ray']['cluster_rss_mb']:.0f} MB RSS")  # fmt: skip


if __name__ == "__main__":
    main()
