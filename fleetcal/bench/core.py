"""`fleetcal bench core`: the calibration core's costs, printed and saved as JSON and PNG.

FK poses/s (batched numpy vs MuJoCo), one twin measurement of 8 poses with every effect on,
one cell-simulation step, one LM solve, one EKF update, one iterative-Jacobian step.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

# The simulation and calibrators load on first use, so building the `fleetcal` parser stays cheap.

SCENARIO = """
name: bench_core
seed: 1
iterations: 1000
cell:
  robots: [{id: r0, model: ROBOT}]
poses: {program: grid, count: 64, per_iteration: 8}
validation: {count: 8}
"""


def _time(fn: Callable[[], object], min_s: float = 0.5) -> float:
    """Median seconds per call over repeated batches lasting at least min_s in total."""
    fn()
    n, samples, t_total = 1, [], 0.0
    while t_total < min_s:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        samples.append(dt / n)
        t_total += dt
        n = min(n * 2, 4096)
    return float(np.median(samples))


def bench_robot(robot: str) -> dict:
    from fleetcal.cells.cell_sim import CellSimulation
    from fleetcal.cells.kinematics import tool_positions
    from fleetcal.cells.scenario_loader import scenario_from_text
    from fleetcal.policies.iterative_jacobian import IterativeJacobianCalibrator
    from fleetcal.policies.kalman import KalmanCalibrator
    from fleetcal.policies.least_squares import LeastSquaresCalibrator
    from fleetcal.policies.problem import problem_for

    sim = CellSimulation(scenario_from_text(SCENARIO.replace("ROBOT", robot)), 0)
    geom = sim.arms[0]
    rng = np.random.default_rng(0)
    n = 1000
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    x = rng.normal(0, 1e-3, 39)
    t_np = _time(lambda: tool_positions(geom, x, q))
    twin = sim.twin
    qs = np.repeat(q[None, : twin.slots], 1, axis=0)
    t_mj = _time(lambda: twin.tool_positions(qs))
    payload = np.zeros((1, twin.slots))
    fault = np.zeros((1, 6))
    q8 = np.zeros((1, twin.slots, 6))
    q8[0] = q[: twin.slots]

    def measure8() -> None:
        truth = sim.truths[0]
        twin.set_geometry_all(truth.effective_parameters()[None], np.array([1.0]))
        p = sim.true_positions(q8, payload, fault)[:, :8]
        sim.tracker.measure(p, rng)

    t_meas = _time(measure8)
    t_step = _time(sim.step)
    pb = problem_for(sim, 0)
    batches = [sim.step().batches[0] for _ in range(10)]
    flat = [b for bs in batches for b in bs]
    lm = LeastSquaresCalibrator()
    lm.reset(pb)
    lm.history.extend(flat[:-1])
    t_lm = _time(lambda: lm.solve(*_stack(flat), lm.x), min_s=1.0)
    ekf = KalmanCalibrator()
    ekf.reset(pb)
    t_ekf = _time(lambda: ekf.update([flat[-1]]))
    ij = IterativeJacobianCalibrator()
    ij.reset(pb)
    t_ij = _time(lambda: ij.update([flat[-1]]))
    return {
        "robot": robot,
        "fk_numpy_poses_per_s": n / t_np,
        "fk_mujoco_poses_per_s": twin.slots / t_mj,
        "twin_measure_8_poses_us": t_meas * 1e6,
        "cell_step_us": t_step * 1e6,
        "cell_step_slots": twin.slots,
        "lm_solve_80_points_ms": t_lm * 1e3,
        "ekf_update_8_points_ms": t_ekf * 1e3,
        "ij_update_8_points_ms": t_ij * 1e3,
    }


def _stack(batches):
    return np.concatenate([b.q for b in batches]), np.concatenate([b.points for b in batches])


def _plot(rows: list[dict], path: Path, title: str) -> None:
    """Per-call costs in microseconds (log axis) and FK throughput, one bar per robot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    costs = [k for k in rows[0] if k.endswith(("_us", "_ms"))]
    rates = [k for k in rows[0] if k.endswith("_per_s")]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 1]})
    width = 0.8 / len(rows)
    for i, r in enumerate(rows):
        us = [r[k] * (1e3 if k.endswith("_ms") else 1.0) for k in costs]
        a.barh(np.arange(len(costs)) + i * width, us, width, label=r["robot"])
        b.barh(np.arange(len(rates)) + i * width, [r[k] for k in rates], width, label=r["robot"])
    a.set_yticks(np.arange(len(costs)) + 0.4 - width / 2, [k.rsplit("_", 1)[0] for k in costs])
    a.set_xscale("log")
    a.set_xlabel("time per call (µs, log scale)")
    b.set_yticks(np.arange(len(rates)) + 0.4 - width / 2, [k[: -len("_per_s")] for k in rates])
    b.set_xscale("log")
    b.set_xlabel("poses per second (log scale)")
    a.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _check_robots(robots: list[str]) -> list[str]:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.robot import BUILTIN_ROBOTS

    bad = [r for r in robots if r not in BUILTIN_ROBOTS]
    if bad or not robots:
        raise ConfigError(
            None,
            "--models (--robots)",
            f"unknown robot(s) {bad}; built-in robots: {list(BUILTIN_ROBOTS)} (models, not counts)",
        )
    twice = sorted({r for r in robots if robots.count(r) > 1})
    if twice:
        raise ConfigError(
            None, "--models (--robots)", f"names {twice} more than once: list each once"
        )
    return robots


def main(robots: list[str], out: Path | None) -> int:
    _check_robots(robots)
    if out is not None:
        from fleetcal.cells.option_values import output_dir

        output_dir(out, "--out")
    console = Console(width=150)
    rows = [bench_robot(r) for r in robots]
    t = Table(title="fleetcal core benchmark (one core, median of repeated calls)")
    t.add_column("metric")
    for r in rows:
        t.add_column(r["robot"], justify="right")
    for k in list(rows[0])[1:]:
        t.add_row(k, *[f"{r[k]:,.1f}" for r in rows])
    console.print(t)
    if out is not None:
        from fleetcal.experiments.provenance import stamp

        out.mkdir(parents=True, exist_ok=True)
        path = out / "bench_core.json"
        st = stamp()
        path.write_text(json.dumps({"rows": rows, **st}, indent=1))
        png = out / "bench_core.png"
        title = (
            f"fleetcal bench core, commit {st['git_commit'][:12]} on {st['machine']['processor']}"
        )
        _plot(rows, png, title)
        console.print(f"written: {path} and {png}")
    return 0


def add_bench_core(bench_subparsers: argparse._SubParsersAction) -> None:
    p = bench_subparsers.add_parser("core", help="costs of FK, twin, LM, EKF")
    p.add_argument(  # --robots: its first name; the other benchmarks' --robots are counts
        "--models",
        "--robots",
        dest="models",
        default="ur5,irb120",
        help="comma list of built-in robot models (default ur5,irb120)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("runs/bench"),
        help="folder for bench_core.json and .png (default runs/bench)",
    )
    p.set_defaults(func=lambda a: main([s for s in a.models.split(",") if s], a.out))
