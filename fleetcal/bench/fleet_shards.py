"""Sharded fleet benchmark (`fleetcal bench fleet --shards 1,2,4 --routers M`): records/s, loss,
decision latency and the CPU of every process against robot count and shard count, with every
router, coordinator and robot simulator a separate process on this machine.

Same workload as the single-coordinator benchmark (fleetcal.bench.fleet): 10-robot cells
batching at ``rate_hz``, about 20 robots a second stepping past their limit, at most one a
second per cell (bench.fleet.crossings: no wait for a free slot in a cell); latency is first
record over the limit -> command at the robot's agent, through the routers.
A row "holds" as bench.fleet.holds judges it: nothing lost, p99 under 100 ms over at least five
decisions, the robots at their rate. CPU is
the share of one core each process used over the measured window, so the per-core cost of a
record is measured, not assumed.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fleetcal.bench.fleet import (
    P99_TARGET_S,
    _stamp,
    crossings,
    holds,
    holds_text,
    largest_text,
    publishing_span,
    warm_up_s,
)
from fleetcal.bench.fleet_mesh import SITE, Mesh

#: a row losing more than this is past the machine: larger fleets of that shard count are skipped
GIVE_UP_LOSS = 0.5


def _plan(n: int, shards: int, cell_size: int, duration_s: float) -> tuple[list[dict], dict]:
    """Cells of each shard, and the crossing time of the robots that step past their limit."""
    n_cells = max(1, -(-n // cell_size))
    cells = [
        (f"c{c:05d}", [f"c{c:05d}r{i:02d}" for i in range(cell_size) if c * cell_size + i < n])
        for c in range(n_cells)
    ]
    per_shard: list[dict] = [{} for _ in range(shards)]
    for i, (c, ids) in enumerate(cells):
        per_shard[i % shards][c] = ids
    return per_shard, crossings([ids for _, ids in cells], cell_size, duration_s)


def _statuses(t, shards: int) -> list[dict]:
    from fleetcal.fleet import keys

    out = []
    for s in range(shards):
        key = keys.status(keys.shard_prefix(SITE, f"g{s}"))
        for _ in range(30):
            r = t.get(key, timeout_s=2.0)
            if r:
                out.append(json.loads(r[0]))
                break
            time.sleep(0.2)
        else:
            raise RuntimeError(f"shard g{s} did not answer its status query")
    return out


def run_row(
    n: int,
    *,
    shards: int,
    routers: int,
    rate_hz: float,
    duration_s: float,
    cell_size: int,
    procs: int,
    workdir: Path,
) -> dict:
    from fleetcal.fleet.transport import Transport, make_config

    row_dir = workdir / f"n{n}_s{shards}_r{routers}"
    row_dir.mkdir()
    per_shard, cross = _plan(n, shards, cell_size, duration_s)
    warm = warm_up_s(n)
    n_sims = max(procs, shards)
    with Mesh(row_dir, routers, shards, n) as mesh:
        mesh.start_infrastructure()
        specs = {}
        for p in range(n_sims):
            s = p % shards
            names = sorted(per_shard[s])[p // shards :: len(range(s, n_sims, shards))]
            part = {c: per_shard[s][c] for c in names}
            if not part:
                continue
            specs[f"sim{p}"] = {
                "endpoint": mesh.endpoint(mesh.router_of(s)),
                "mode": "client",
                "site": SITE,
                "group": f"g{s}",
                "cells": part,
                "rate_hz": rate_hz,
                "duration_s": warm + duration_s,
                "batch": True,
                "calib_s": 0.5,
                "robots": {
                    r: {"step_at_s": t, "step_m": 1e-3}
                    for r, t in cross.items()
                    if any(r in ids for ids in part.values())
                },
                "warmup_s": 0.5,
                "wait_coordinator_s": 30.0,
                "linger_s": 0.5,
                "seed": p,
                "out": str(row_dir / f"sim{p}.json"),
            }
        with Transport(make_config(mode="client", connect=[mesh.endpoint(0)])) as t:
            _statuses(t, shards)
            mesh.start_sims(specs)
            time.sleep(0.5 + warm)
            c0, t0 = mesh.cpu_seconds(), time.monotonic()
            s0 = sum(st["counters"].get("records_ingested", 0) for st in _statuses(t, shards))
            time.sleep(max(0.0, duration_s - 1.0))
            c1, t1 = mesh.cpu_seconds(), time.monotonic()
            s1 = sum(st["counters"].get("records_ingested", 0) for st in _statuses(t, shards))
            for name in specs:
                mesh.wait(name, 120 + n / 100)
            time.sleep(1.2)  # let the queues drain and the snapshots refresh
            final = _statuses(t, shards)
        mesh.stop()
    res = [json.loads(Path(sp["out"]).read_text()) for sp in specs.values()]
    cpu = {k: 100.0 * (c1[k] - c0[k]) / (t1 - t0) for k in c1 if k in c0}
    window = (s1 - s0) / (t1 - t0)
    return _row(n, shards, routers, rate_hz, warm + duration_s, res, final, cpu, window, len(cross))


def _row(n, shards, routers, rate_hz, total_s, res, final, cpu, window, crossings=None) -> dict:
    published = sum(r["published"] for r in res)
    ingested = sum(st["counters"].get("records_ingested", 0) for st in final)
    lat = np.array([x for r in res for x in r["latencies_s"]])
    ticks, span_s = publishing_span(total_s, rate_hz)
    late = max(r["ticks_late"] for r in res) / ticks if res else 0.0

    def role(prefix: str) -> list[float]:
        return [v for k, v in cpu.items() if k.startswith(prefix)]

    row = {
        "robots": n,
        "shards": shards,
        "routers": routers,
        "offered_per_s": n * rate_hz,
        "ingested_per_s": ingested / span_s,
        "window_per_s": window,
        "published": published,
        "ingested": ingested,
        "lost": published - ingested,
        "loss": (published - ingested) / published if published else 0.0,
        "overload": sum(st["counters"].get("rejected_overload", 0) for st in final),
        "seq_gaps": sum(st["counters"].get("records_missing", 0) for st in final),
        "rejected": sum(
            v for st in final for k, v in st["counters"].items() if k.startswith("rejected_")
        ),
        "decisions": len(lat),
        "p50_ms": float(np.percentile(lat, 50) * 1e3) if len(lat) else None,
        "p99_ms": float(np.percentile(lat, 99) * 1e3) if len(lat) else None,
        "max_ms": float(lat.max() * 1e3) if len(lat) else None,
        "cpu_pct": cpu,
        "router_cpu_pct": sum(role("router")),
        "coordinator_cpu_pct": sum(role("shard")),
        "coordinator_max_cpu_pct": max(role("shard"), default=0.0),
        "sim_cpu_pct": sum(role("sim")),
        "late_tick_fraction": late,
        "load_avg_1m": os.getloadavg()[0],
    }
    row["total_cpu_pct"] = row["router_cpu_pct"] + row["coordinator_cpu_pct"] + row["sim_cpu_pct"]
    row["crossings"] = crossings  # scripted: what holds() judges the decisions against
    row["holds"] = holds(row)
    return row


def fmt(r: dict) -> str:
    if "error" in r:
        return f"robots={r['robots']:>6} shards={r['shards']} routers={r['routers']} {r['error']}"
    p50 = f"{r['p50_ms']:.1f}" if r["p50_ms"] is not None else "-"
    p99 = f"{r['p99_ms']:.1f}" if r["p99_ms"] is not None else "-"
    return (
        f"robots={r['robots']:>6} shards={r['shards']} routers={r['routers']} "
        f"records/s={r['ingested_per_s']:>8.0f} (offered {r['offered_per_s']:.0f}) "
        f"lost={r['lost']} ({100 * r['loss']:.3f}%) p50={p50} ms p99={p99} ms "
        f"(n={r['decisions']}) cpu% routers={r['router_cpu_pct']:.0f} "
        f"coordinators={r['coordinator_cpu_pct']:.0f} (max {r['coordinator_max_cpu_pct']:.0f}) "
        f"sims={r['sim_cpu_pct']:.0f} late={100 * r['late_tick_fraction']:.1f}% "
        f"load={r['load_avg_1m']:.1f} holds={holds_text(r['holds'], r['decisions'])}"
    )


def run(
    sizes: list[int],
    shard_counts: list[int],
    out: Path,
    *,
    routers: int = 1,
    rate_hz: float = 10.0,
    duration_s: float = 10.0,
    cell_size: int = 10,
    procs: int = 2,
) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    stamp = _stamp()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_shards_") as tmp:
        for shards in shard_counts:
            for n in sizes:
                try:
                    row = run_row(
                        n,
                        shards=shards,
                        routers=routers,
                        rate_hz=rate_hz,
                        duration_s=duration_s,
                        cell_size=cell_size,
                        procs=procs,
                        workdir=Path(tmp),
                    )
                except RuntimeError as exc:  # a shard too swamped to answer: the limit
                    row = {"robots": n, "shards": shards, "routers": routers, "error": str(exc)}
                    row["holds"] = False
                rows.append(row)
                print(fmt(row), flush=True)
                if "error" in row or row["loss"] > GIVE_UP_LOSS:
                    print(f"{shards} shard(s): past this machine's limit, larger fleets skipped")
                    break
    largest = {
        s: max((r["robots"] for r in rows if r["shards"] == s and r["holds"]), default=None)
        for s in shard_counts
    }
    result = {
        "stamp": stamp,
        "settings": {
            "rate_hz": rate_hz,
            "duration_s": duration_s,
            "cell_size": cell_size,
            "procs": procs,
            "routers": routers,
            "p99_target_ms": P99_TARGET_S * 1e3,
        },
        "rows": rows,
        "largest_holding": largest,
    }
    (out / "bench_fleet_shards.json").write_text(json.dumps(result, indent=2))
    return result


def main_from_args(args) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import int_list, output_dir, warn_replaced

    # SIGTERM unwinds like an exception, so the mesh's processes are killed on the way out
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    sizes = int_list(args.robots, "--robots")
    shard_counts = int_list(args.shards, "--shards")
    output_dir(Path(args.out), "--out")
    if args.routers < 1:
        raise ConfigError(None, "--routers", f"must be at least 1, not {args.routers}")
    if args.no_batch:
        raise ConfigError(None, "--no-batch", "the sharded benchmark always batches per cell")
    warn_replaced(
        Path(args.out) / "bench_fleet_shards.json", "this benchmark replaces it when it ends"
    )
    res = run(
        sizes,
        shard_counts,
        Path(args.out),
        routers=args.routers,
        rate_hz=args.rate_hz,
        duration_s=args.duration_s,
        cell_size=args.cell_size,
        procs=args.procs,
    )
    for s, n in res["largest_holding"].items():
        shown = largest_text([r for r in res["rows"] if r["shards"] == s], n)
        print(f"{s} shard(s): largest fleet holding zero loss and p99 < 100 ms: {shown}")
    print(f"wrote {Path(args.out) / 'bench_fleet_shards.json'}")
    return 0
