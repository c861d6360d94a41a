"""fleet_factory: several cells with lifelong drift, run end to end against the real coordinator
daemon, comparing recalibration schedulers (periodic maintenance, a simple threshold, the drift
detector) on what a plant manager pays for.

For each scheduler a fresh ``fleetcal coordinator`` subprocess (127.0.0.1, its own SQLite
journal, its trigger switches from the factory settings) serves the same floor: the same cells,
seeds, drift and tracker noise (common random numbers: the simulation's draws never depend on
what the robots do), so differences are the schedulers'. Scored per scheduler, from what the
robots actually did and the simulation's truth:

- out of tolerance: robot-iterations PRODUCING while the true E_rms of the estimate in use
  exceeds the tolerance, over all robot-iterations (and over producing ones);
- downtime: robot-iterations spent calibrating (and the same in robot-hours of sim time);
- calibrations performed (by the coordinator's reason);
- constraint violations: iterations where a cell had more than k arms calibrating, or two
  overlapping arms calibrated together (must be 0), plus the coordinator's own counter.

Determinism: the simulation is deterministic per seed; the network is not. A command normally
reaches the robots within the per-iteration wait; when the host stalls it starts one iteration
later, which can move a calibration (and everything after it) by an iteration. The JSON records
how many commands arrived after the run ended (``late_commands``).
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import yaml

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.factory_floor import CALIBRATING, PRODUCING, FloorResult, run_floor
from fleetcal.experiments.factory_settings import FactorySettings, deep_merge
from fleetcal.fleet.overlap import overlapping_pairs
from fleetcal.fleet.store import journal_files


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class CoordinatorProcess:
    """``fleetcal coordinator`` as a subprocess on 127.0.0.1 with JSON logs in a file."""

    def __init__(self, workdir: Path, config: dict) -> None:
        self.workdir = workdir
        self.port, self.http_port = free_port(), free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.config_path = workdir / "coordinator.yaml"
        self.config_path.write_text(yaml.safe_dump(config, sort_keys=False))
        self.log_path = workdir / "coordinator.log"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout_s: float = 30.0) -> CoordinatorProcess:
        cmd = [
            sys.executable,
            "-m",
            "fleetcal.cli.coordinator",
            "coordinator",
            "--config",
            str(self.config_path),
            "--listen",
            self.endpoint,
            "--db",
            str(self.workdir / "coordinator.db"),
            "--http-port",
            str(self.http_port),
        ]
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=log)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"coordinator exited: {self.log_path.read_text()[-2000:]}")
            if "coordinator started" in self.log_path.read_text():
                return self
            time.sleep(0.05)
        self.stop()
        raise RuntimeError(f"coordinator did not start within {timeout_s} s")

    def stop(self, timeout_s: float = 15.0) -> int | None:
        if self.proc is None or self.proc.poll() is not None:
            return self.proc.returncode if self.proc else None
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(5)


def coordinator_config(
    settings: FactorySettings, scheduler: str, workspaces: dict, dt: float, n_robots: int
) -> dict:
    """The scheduler's coordinator config: common part, its overrides, and the floor's facts
    (chart sampling = one iteration of sim time, budget sized to this fleet, workspaces)."""
    if scheduler not in settings.schedulers:
        raise ValueError(f"unknown scheduler {scheduler!r}; known: {sorted(settings.schedulers)}")
    cfg = deep_merge(settings.coordinator, settings.schedulers[scheduler])
    return deep_merge(
        cfg,
        {
            "site": settings.site,
            "triggers": {"sample_period_s": dt},
            "budget": {"fleet_size": n_robots},
            "scheduler": {"k_per_cell": settings.k_per_cell},
            "workspaces": workspaces,
        },
    )


def floor_workspaces(scenario: str | Path, settings: FactorySettings) -> dict:
    """Reach spheres of every arm on the floor: cell i sits ``cell_spacing_m`` * i along y."""
    loaded = load_scenario(scenario)
    out = {}
    for i, spec in enumerate(settings.cells):
        for rid, rb, entry in zip(
            loaded.robot_ids, loaded.robots, loaded.scenario.cell.robots, strict=True
        ):
            x, y, z = entry.base.position_m
            out[f"{spec.name}-{rid}"] = {
                "base_m": [x, y + i * settings.cell_spacing_m, z],
                "reach_m": rb.reach,
            }
    return out


def violations(floor: FloorResult, k: int, pairs: list[tuple[str, str]]) -> dict[str, int]:
    """Constraint violations in what the robots did: (cell, iteration)s with more than k arms
    calibrating, and (pair, iteration)s where two overlapping arms calibrated together."""
    over_k = overlap = 0
    for c in floor.cells:
        cal = c.log.state == CALIBRATING
        over_k += int(np.sum(cal.sum(axis=0) > k))
        idx = {r: i for i, r in enumerate(c.robot_ids)}
        for a, b in pairs:
            if a in idx and b in idx:
                overlap += int(np.sum(cal[idx[a]] & cal[idx[b]]))
    return {"over_k": over_k, "overlap": overlap, "total": over_k + overlap}


def score(
    floor: FloorResult, settings: FactorySettings, pairs: list[tuple[str, str]], dt: float
) -> dict:
    state = np.concatenate([c.log.state for c in floor.cells])
    e = np.concatenate([c.log.e_true_mm for c in floor.cells])
    producing = state == PRODUCING
    out_tol = producing & (e > settings.tolerance_mm)
    n = state.size
    reasons = Counter(
        cmd["reason"]
        for c in floor.cells
        for cmd in c.log.commands
        if cmd["action"] == "recalibrate"
    )
    counters = floor.status.get("counters", {})
    e_prod = e[producing]
    return {
        "robot_iterations": int(n),
        "out_of_tolerance_fraction": float(out_tol.sum() / n),
        "out_of_tolerance_producing_fraction": float(out_tol.sum() / max(producing.sum(), 1)),
        "downtime_fraction": float((~producing).sum() / n),
        "downtime_robot_h": float((~producing).sum() * dt / 3600.0),
        "calibrations": int(sum(reasons.values())),
        "calibrations_by_reason": dict(reasons),
        "e_rms_producing_mean_mm": float(e_prod.mean()) if e_prod.size else float("nan"),
        "e_rms_producing_p95_mm": float(np.percentile(e_prod, 95)) if e_prod.size else float("nan"),
        "constraint_violations": violations(floor, settings.k_per_cell, pairs),
        "coordinator_constraint_violations": int(counters.get("constraint_violations", 0)),
        "coordinator_counters": counters,
        "coordinator_triggers": floor.status.get("triggers", {}),
        "late_commands": floor.late_commands,
        "floor_wall_s": round(floor.wall_s, 2),
    }


def _fresh_journal(db: Path) -> None:
    """Remove an earlier comparison's journal: each scheduler starts from an empty fleet,
    not from the robots, charts and commands of the last run in this folder."""
    for path in journal_files(str(db)):
        Path(path).unlink(missing_ok=True)


def run_scheduler(
    scenario: str | Path,
    settings: FactorySettings,
    scheduler: str,
    workdir: Path,
    iterations: int,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict, FloorResult]:
    loaded = load_scenario(scenario)
    dt = loaded.scenario.iteration_period_s
    ws = floor_workspaces(scenario, settings)
    pairs = overlapping_pairs({r: (w["base_m"], w["reach_m"]) for r, w in ws.items()})
    cfg = coordinator_config(settings, scheduler, ws, dt, len(ws))
    workdir.mkdir(parents=True, exist_ok=True)
    _fresh_journal(workdir / "coordinator.db")
    coord = CoordinatorProcess(workdir, cfg).start()
    t0 = time.perf_counter()
    try:
        floor = run_floor(scenario, settings, coord.endpoint, iterations, progress)
    finally:
        rc = coord.stop()
    result = score(floor, settings, pairs, dt)
    result.update(
        scheduler=scheduler,
        wall_s=round(time.perf_counter() - t0, 2),
        coordinator_exit=rc,
        overlap_pairs=[list(p) for p in pairs],
    )
    return result, floor


def traces(floor: FloorResult) -> dict:
    return {
        rid: {
            "e_true_mm": np.round(c.log.e_true_mm[a], 4).tolist(),
            "ewma_mm": [
                None if not np.isfinite(v) else round(float(v), 4) for v in c.log.ewma_mm[a]
            ],
            "calibrating": c.log.state[a].astype(int).tolist(),
        }
        for c in floor.cells
        for a, rid in enumerate(c.robot_ids)
    }


def compare(
    scenario: str | Path,
    settings: FactorySettings,
    schedulers: list[str],
    out_dir: Path,
    iterations: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict:
    """Run each scheduler against its own coordinator; return (and write) the results doc."""
    from fleetcal.experiments.provenance import stamp

    loaded = load_scenario(scenario)
    K = iterations or settings.iterations or loaded.scenario.iterations
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results, all_traces = {}, {}
    for name in schedulers:
        cb = None if progress is None else (lambda d, t, _n=name: progress(_n, d, t))
        res, floor = run_scheduler(scenario, settings, name, out_dir / name, K, cb)
        results[name], all_traces[name] = res, traces(floor)
    doc = {
        "schema": "fleetcal.factory/1",
        "scenario": str(scenario),
        "settings": settings.model_dump(),
        "iterations": K,
        "iteration_period_s": loaded.scenario.iteration_period_s,
        "sim_hours": K * loaded.scenario.iteration_period_s / 3600.0,
        "schedulers": results,
        "wall_time_s": round(time.perf_counter() - t0, 2),
        "provenance": stamp(),
    }
    (out_dir / "factory.json").write_text(json.dumps(doc, indent=1))
    (out_dir / "traces.json").write_text(json.dumps(all_traces))
    return doc


def table(doc: dict):
    """The comparison as a rich Table."""
    from rich.table import Table

    s = doc["settings"]
    t = Table(
        title=(
            f"{Path(doc['scenario']).stem}: {len(s['cells'])} cells, "
            f"{doc['iterations']} iterations "
            f"({doc['sim_hours']:.1f} h sim), tolerance {s['tolerance_mm']} mm, "
            f"k = {s['k_per_cell']}"
        )
    )
    for col in (
        "scheduler",
        "out of tol. (robot-time)",
        "out of tol. (producing)",
        "downtime",
        "downtime robot-h",
        "calibrations (reasons)",
        "E_rms mean / p95 mm",
        "violations robots / coord.",
        "wall s",
    ):
        t.add_column(col, justify="left" if col.startswith(("sched", "calib")) else "right")
    for name, r in doc["schedulers"].items():
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(r["calibrations_by_reason"].items()))
        t.add_row(
            name,
            f"{100 * r['out_of_tolerance_fraction']:.1f} %",
            f"{100 * r['out_of_tolerance_producing_fraction']:.1f} %",
            f"{100 * r['downtime_fraction']:.1f} %",
            f"{r['downtime_robot_h']:.1f}",
            f"{r['calibrations']} ({reasons})" if reasons else "0",
            f"{r['e_rms_producing_mean_mm']:.3f} / {r['e_rms_producing_p95_mm']:.3f}",
            f"{r['constraint_violations']['total']} / {r['coordinator_constraint_violations']}",
            f"{r['wall_s']:.1f}",
        )
    return t
