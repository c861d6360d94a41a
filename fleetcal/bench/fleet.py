"""Fleet benchmark: telemetry ingested per second, loss, decision latency and coordinator CPU
against fleet size, with real processes on 127.0.0.1.

For each size a fresh coordinator process runs against ``procs`` scripted-robot processes
(fleetcal.experiments.simrobot) publishing at ``rate_hz`` with per-cell batching. A few robots per
second step past their error limit, spread so that no cell queues two of them; decision latency
is the time from the first published record over the limit to the command's arrival at the
robot's agent (both wall clock on this machine). A size "holds" when nothing is lost, p99
latency is under 100 ms over at least MIN_DECISIONS decisions and the robots kept their rate;
with fewer decisions and nothing failed yet it is not judged (None).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import psutil

P99_TARGET_S = 0.100
#: a p99 of fewer decisions than this is little more than its largest one: the row is not judged
MIN_DECISIONS = 5
LATE_LIMIT = 0.05


def publishing_span(total_s: float, rate_hz: float) -> tuple[float, float]:
    """(ticks, span_s) of a robot that publishes at t = 0, 1/rate, ... while t < total_s:
    ceil(total_s x rate) ticks, each standing for one period (dividing the records by
    total_s would count one period too many)."""
    ticks = total_s * rate_hz
    return ticks, math.ceil(ticks - 1e-9) / rate_hz


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stamp() -> dict:
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).parent,  # the checkout this code runs from, not the caller's cwd
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        from importlib.metadata import version

        zver = version("eclipse-zenoh")
    except Exception:  # not installed as a distribution
        zver = "unknown"
    return {
        "git_commit": commit or "unknown",
        "host": platform.node(),
        "cpu": cpu,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "zenoh": zver,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }


def _status(endpoint: str, site: str) -> dict:
    from fleetcal.fleet import keys
    from fleetcal.fleet.transport import Transport, make_config

    with Transport(make_config(listen=[], connect=[endpoint])) as t:
        for _ in range(30):
            r = t.get(keys.status(site), timeout_s=2.0)
            if r:
                return json.loads(r[0])
            time.sleep(0.2)
    raise RuntimeError("coordinator status query got no reply")


def warm_up_s(n: int) -> float:
    """Seconds every robot publishes before the first crossing (the fleet's start)."""
    return 2.0 + n / 2000.0


def crossings(cells: list[list[str]], cell_size: int, duration_s: float) -> dict[str, float]:
    """When each crossing robot steps past its limit (s from the start): about 20 a second
    fleet-wide, at most one per robot, round-robin over cells, and at most one a second per
    cell, so that k_per_cell 2 and 0.5 s calibrations never queue them: the latency measured
    is the coordinator's, not a wait for a free slot in a cell. A short cell keeps its turns
    in the round-robin, empty, so that every round takes as long as a full one."""
    n = sum(len(ids) for ids in cells)
    turns = [ids[i] if i < len(ids) else None for i in range(cell_size) for ids in cells]
    n_turns = min(len(turns), int(20 * (duration_s - 1.0)))
    n_turns = min(n_turns, len(cells) * max(1, int(duration_s - 1.5)))
    span_s, start = duration_s - 1.5, 1.0 + warm_up_s(n)
    return {
        r: start + i * span_s / max(n_turns, 1)
        for i, r in enumerate(turns[:n_turns])
        if r is not None
    }


def run_size(
    n: int,
    *,
    rate_hz: float,
    duration_s: float,
    cell_size: int,
    batch: bool,
    procs: int,
    workdir: Path,
) -> dict:
    """Benchmark one fleet size; return its row."""
    site, port = "bench", _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    n_cells = max(1, -(-n // cell_size))
    cells = {
        f"c{c:04d}": [f"c{c:04d}r{i:02d}" for i in range(cell_size) if c * cell_size + i < n]
        for c in range(n_cells)
    }
    warm = warm_up_s(n)
    cross = crossings(list(cells.values()), cell_size, duration_s)
    cfg = workdir / f"coord{n}.json"
    cfg.write_text(
        json.dumps(
            {
                "site": site,
                "db": str(workdir / f"coord{n}.db"),
                "http_port": 0,
                "scheduler": {"k_per_cell": 2},
                "stale_after_s": 5.0,
                "budget": {"fleet_size": max(n, 1)},
            }
        )
    )
    log = open(workdir / f"coord{n}.log", "w")  # noqa: SIM115 - closed below
    coord = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fleetcal.cli.coordinator",
            "coordinator",
            "--config",
            str(cfg),
            "--listen",
            endpoint,
        ],
        stderr=log,
        stdout=log,
    )
    try:
        _status(endpoint, site)
        cp = psutil.Process(coord.pid)
        names = list(cells)
        sims = []
        for p in range(procs):
            part = {c: cells[c] for c in names[p::procs]}
            if not part:
                continue
            spec = {
                "endpoint": endpoint,
                "site": site,
                "cells": part,
                "rate_hz": rate_hz,
                "duration_s": warm + duration_s,
                "batch": batch,
                "calib_s": 0.5,
                "robots": {
                    r: {"step_at_s": t, "step_m": 1e-3}
                    for r, t in cross.items()
                    if any(r in ids for ids in part.values())
                },
                "warmup_s": 0.5,
                "linger_s": 0.5,
                "seed": p,
                "out": str(workdir / f"sim{n}_{p}.json"),
            }
            sp = workdir / f"sim{n}_{p}.spec.json"
            sp.write_text(json.dumps(spec))
            sims.append(
                subprocess.Popen(
                    [sys.executable, "-m", "fleetcal.experiments.simrobot", str(sp)],
                    stderr=subprocess.DEVNULL,
                )
            )
        time.sleep(0.5 + warm)
        c0, t0 = cp.cpu_times(), time.monotonic()
        snap0 = _status(endpoint, site)
        time.sleep(max(0.0, duration_s - 1.0))
        c1, t1 = cp.cpu_times(), time.monotonic()
        snap1 = _status(endpoint, site)
        # The snapshot's own time: it is refreshed every 0.5 s, so the query's time would
        # credit up to half a second of records to the wrong side of the window.
        s0, s1 = (s["counters"].get("records_ingested", 0) for s in (snap0, snap1))
        window_s = float(snap1["t"]) - float(snap0["t"])  # 0: one snapshot seen twice
        for s in sims:
            s.wait(120)
        time.sleep(1.2)  # let the queue drain and the snapshot refresh
        st = _status(endpoint, site)
        res = [json.loads((workdir / f"sim{n}_{p}.json").read_text()) for p in range(len(sims))]
    finally:
        coord.send_signal(signal.SIGTERM)
        try:
            coord.wait(20)
        except subprocess.TimeoutExpired:
            coord.kill()
        log.close()
    published = sum(r["published"] for r in res)
    c = st["counters"]
    ingested = c.get("records_ingested", 0)
    lat = np.array([x for r in res for x in r["latencies_s"]])
    ticks, span_s = publishing_span(warm + duration_s, rate_hz)
    late = max(r["ticks_late"] for r in res) / ticks if res else 0.0
    row = {
        "robots": n,
        "cells": n_cells,
        "crossings": len(cross),
        "offered_per_s": n * rate_hz,
        "ingested_per_s": ingested / span_s,
        "window_per_s": (s1 - s0) / window_s if window_s > 0 else None,
        "published": published,
        "ingested": ingested,
        "lost": published - ingested,
        "loss": (published - ingested) / published if published else 0.0,
        "seq_gaps": c.get("records_missing", 0),
        "overload": c.get("rejected_overload", 0),
        "rejected": sum(v for k, v in c.items() if k.startswith("rejected_")),
        "decisions": len(lat),
        "p50_ms": float(np.percentile(lat, 50) * 1e3) if len(lat) else None,
        "p99_ms": float(np.percentile(lat, 99) * 1e3) if len(lat) else None,
        "max_ms": float(lat.max() * 1e3) if len(lat) else None,
        "coordinator_internal_p99_ms": st.get("gauges", {}).get("decision_p99_ms"),
        "coordinator_cpu_pct": 100.0 * ((c1.user + c1.system) - (c0.user + c0.system)) / (t1 - t0),
        "late_tick_fraction": late,
        "load_avg_1m": os.getloadavg()[0],
    }
    row["holds"] = holds(row)
    return row


def holds(row: dict) -> bool | None:
    """True when nothing was lost, the robots kept their rate and p99 is under the target;
    False as soon as one of them fails, or when the coordinator decided fewer crossings
    than MIN_DECISIONS of the at least as many scripted (or none at all); None where the
    size scripts too few crossings (at most one per robot) for a p99 to judge."""
    p99, decided = row["p99_ms"], row["decisions"]
    scripted = row.get("crossings")
    if row["lost"] or row["late_tick_fraction"] >= LATE_LIMIT:
        return False
    if p99 is not None and p99 >= P99_TARGET_S * 1e3:
        return False
    if scripted and decided == 0:
        return False
    if decided < MIN_DECISIONS:
        return False if scripted is not None and scripted >= MIN_DECISIONS else None
    return True


def holds_text(verdict: bool | None, decisions: int) -> str:
    """The verdict as the benchmark lines print it."""
    if verdict is None:
        return f"not judged ({decisions} decisions < {MIN_DECISIONS})"
    return str(verdict)


def largest_text(rows: list[dict], largest: int | None) -> str:
    """The summary's answer: a size, or whether the sizes failed or were too small to judge."""
    if largest is not None:
        return str(largest)
    if all(r.get("holds", False) is None for r in rows):
        return f"none judged (each size scripts fewer than {MIN_DECISIONS} crossings)"
    return "none of these sizes"


def plot(rows: list[dict], stamp: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["robots"] for r in rows]
    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    ax[0, 0].plot(n, [r["offered_per_s"] for r in rows], "k--", label="offered")
    ax[0, 0].plot(n, [r["ingested_per_s"] for r in rows], "o-", label="ingested")
    ax[0, 0].set(title="telemetry records / s", xscale="log", yscale="log")
    ax[0, 0].legend()
    ax[0, 1].plot(n, [r["p50_ms"] or np.nan for r in rows], "o-", label="p50")
    ax[0, 1].plot(n, [r["p99_ms"] or np.nan for r in rows], "s-", label="p99")
    ax[0, 1].axhline(P99_TARGET_S * 1e3, color="r", ls=":", label="100 ms target")
    ax[0, 1].set(title="decision latency (ms)", xscale="log", yscale="log")
    ax[0, 1].legend()
    ax[1, 0].plot(n, [r["coordinator_cpu_pct"] for r in rows], "o-")
    ax[1, 0].set(title="coordinator CPU (% of one core)", xscale="log")
    ax[1, 1].plot(n, [100 * r["loss"] for r in rows], "o-")
    ax[1, 1].set(title="loss (%)", xscale="log")
    for a in ax.flat:
        a.set_xlabel("robots")
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle(
        f"fleetcal bench fleet - {stamp['git_commit']} - {stamp['cpu']} x{stamp['cpus']}",
        fontsize=9,
    )
    with warnings.catch_warnings():  # one size: log axes of one point, limits of one value
        warnings.filterwarnings("ignore", "Attempting to set identical", UserWarning)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
    plt.close(fig)


def run(
    sizes: list[int],
    out: Path,
    *,
    rate_hz: float = 10.0,
    duration_s: float = 10.0,
    cell_size: int = 10,
    batch: bool = True,
    procs: int = 2,
) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    stamp = _stamp()
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_fleet_") as tmp:
        for n in sizes:
            row = run_size(
                n,
                rate_hz=rate_hz,
                duration_s=duration_s,
                cell_size=cell_size,
                batch=batch,
                procs=procs,
                workdir=Path(tmp),
            )
            rows.append(row)
            print(_fmt(row), flush=True)
    holding = [r["robots"] for r in rows if r["holds"]]
    result = {
        "stamp": stamp,
        "settings": {
            "rate_hz": rate_hz,
            "duration_s": duration_s,
            "cell_size": cell_size,
            "batch": batch,
            "procs": procs,
            "p99_target_ms": P99_TARGET_S * 1e3,
        },
        "rows": rows,
        "largest_holding": max(holding) if holding else None,
    }
    (out / "bench_fleet.json").write_text(json.dumps(result, indent=2))
    plot(rows, stamp, out / "bench_fleet.png")
    return result


def _fmt(r: dict) -> str:
    p50 = f"{r['p50_ms']:.1f}" if r["p50_ms"] is not None else "-"
    p99 = f"{r['p99_ms']:.1f}" if r["p99_ms"] is not None else "-"
    return (
        f"robots={r['robots']:>6} records/s={r['ingested_per_s']:>9.0f} "
        f"(offered {r['offered_per_s']:.0f}) lost={r['lost']} ({100 * r['loss']:.3f}%) "
        f"p50={p50} ms p99={p99} ms (n={r['decisions']}) "
        f"cpu={r['coordinator_cpu_pct']:.0f}% late={100 * r['late_tick_fraction']:.1f}% "
        f"holds={holds_text(r['holds'], r['decisions'])}"
    )


def main_from_args(args: argparse.Namespace) -> int:
    from fleetcal.cells.option_values import int_list, output_dir, warn_replaced

    sizes = int_list(args.robots, "--robots")
    output_dir(Path(args.out), "--out")
    warn_replaced(
        Path(args.out) / "bench_fleet.json", "this benchmark replaces it and its plot when it ends"
    )
    res = run(
        sizes,
        Path(args.out),
        rate_hz=args.rate_hz,
        duration_s=args.duration_s,
        cell_size=args.cell_size,
        batch=not args.no_batch,
        procs=args.procs,
    )
    shown = largest_text(res["rows"], res["largest_holding"])
    print(f"largest fleet holding zero loss and p99 < 100 ms: {shown}")
    print(f"wrote {Path(args.out) / 'bench_fleet.json'} and bench_fleet.png")
    return 0
