"""`fleetcal bench cell`: throughput of the multi-agent calibration cell against arm count.

Each robot count runs in its own process pinned to one core (BLAS threads 1), so peak memory
is that count's alone and the figure is a one-core figure. The cell is
cells.cell_layouts.grid_cell (UR5s 1.3 m apart, grid program of 27 poses, 8 measured and 8
validation poses per step, every truth effect on) driven by small random actions through
CalibrationCell. Per count it reports:

  step-only    agent-steps/s over `--steps` steps after `--warmup`, warm (the FCL memo on:
               a grid program re-measures its 27 poses, so after the warm-up most instants
               are hits) and cold (memo off: every instant computed, as for poses never
               seen before; with the memo on, such a check also pays the memo's
               bookkeeping, about 18 us at 4 arms)
  episodes     agent-steps/s over `--episodes` whole episodes (reset + 40 iterations), warm
               and cold (bench.cell_episodes), their ratio to step-only, the reset time
               and the resets' share of the episodes' CPU time (timed within the same
               episodes, so unlike the ratio it does not drift with a shared machine's
               speed between the step-only and the episode runs)
  PettingZoo   pettingzoo.test.performance_benchmark's turns/s on the AEC env (resets
               included; `--no-pettingzoo` skips its 5 s per count)

Time shares of the cold step come from timing the cell's own stages:

  twin        CellSimulation.step minus the FCL check (disturbances, MuJoCo, tracker)
  fcl         the shared-workspace check (collisions, clearance, sight lines)
  observation the agents' half (cells/agent_pass.py): action -> estimate, residuals,
              Jacobian, Gauss-Newton step, observation layout, true E_rms and reward
  estimator   the rest of a step: the action check, context columns, infos, the trace

The MuJoCo column is the CPU time of the twin's four MuJoCo passes per arm and step, timed
on the cell's own model after the run, and in brackets the agent-steps per CPU-s that this
work alone would allow: the ceiling of the cell as its twin is built, whatever the rest costs.

Rates are wall clock; "per CPU-s" divides by the process's CPU time instead, which is the
fairer figure on a shared machine (another process on the same core inflates wall time).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

DEFAULT_ROBOTS = "1,2,4,8,16,32,64"
STAGES = ("twin", "fcl", "observation", "estimator")
EPISODE_ITERATIONS = 40
MAX_ROBOTS = 1024  # a grid cell of more arms is not a work cell (and its file passes 1 MiB)


def timed(fn, acc: dict, key: str, clock=time.perf_counter):
    """fn, adding the time each call takes (by ``clock``) to acc[key]."""

    def wrapper(*a, **k):
        t0 = clock()
        try:
            return fn(*a, **k)
        finally:
            acc[key] += clock() - t0

    return wrapper


def measure(n_robots: int, steps: int, warmup: int, cold: bool, seed: int = 0) -> dict:
    """One robot count, in this process: rates, stage shares, peak RSS."""
    from fleetcal.cells import calibration_cell
    from fleetcal.cells.calibration_cell import CalibrationCell
    from fleetcal.cells.calibration_mdp import P_MAX
    from fleetcal.cells.cell_layouts import grid_cell

    t0 = time.perf_counter()
    loaded = grid_cell(n_robots, iterations=warmup + steps + 1)
    cell = CalibrationCell(loaded)
    cell.reset()
    build_s = time.perf_counter() - t0
    world = cell.workspace
    if world is not None and cold:
        world._cache_entries = 0
    rng = np.random.default_rng(seed)
    acc = dict.fromkeys(STAGES, 0.0)
    acc["sim"] = 0.0

    def act() -> np.ndarray:
        return rng.uniform(-0.1, 0.1, (n_robots, P_MAX))

    for _ in range(warmup):
        cell.step(act())
    if world is not None:
        world.check = timed(world.check, acc, "fcl")
        hits0, slots0 = world.stats.cache_hits, world.stats.slots
    cell.sim.step = timed(cell.sim.step, acc, "sim")
    agent_step = calibration_cell.agent_step  # a module name: the step looks it up there
    calibration_cell.agent_step = timed(agent_step, acc, "observation")
    actions = [act() for _ in range(steps)]
    skipped = occluded = 0
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, _, _, infos = cell.step(a)
            skipped += sum(i["skipped_collision"] for i in infos)
            occluded += sum(i["lost_occlusion"] for i in infos)
        total = time.perf_counter() - t0
        cpu = time.process_time() - c0
    finally:
        calibration_cell.agent_step = agent_step
    acc["twin"] = acc["sim"] - acc["fcl"]
    acc["estimator"] = total - acc["sim"] - acc["observation"]
    hits = (world.stats.cache_hits - hits0) if world is not None else 0
    slots = (world.stats.slots - slots0) if world is not None else 0
    return {
        "robots": n_robots,
        "steps": steps,
        "cell_steps_per_s": steps / total,
        "agent_steps_per_s": steps * n_robots / total,
        "step_ms": total / steps * 1e3,
        # CPU time of this process: what the figure would be on an otherwise idle core.
        "agent_steps_per_cpu_s": steps * n_robots / cpu,
        "share": {k: acc[k] / total for k in STAGES},
        "fcl_cache_hit_rate": hits / slots if slots else None,
        "skipped_collision_per_step": skipped / steps,
        "lost_occlusion_per_step": occluded / steps,
        "build_s": build_s,
        "mujoco_us_per_arm_step": mujoco_floor_us(cell.sim.twin, max(20, 800 // n_robots))
        / n_robots,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def mujoco_floor_us(twin, repeats: int = 200) -> float:
    """CPU microseconds of the twin's four MuJoCo passes of one step (kinematics, centres
    of mass and RNE for the holding torques, kinematics again at the deflected angles), on
    its own model: work a step pays per replica whatever the Python around it costs, so
    1e6 / (this / arms) caps the agent-steps per CPU-s of the cell as the twin is built."""
    import mujoco

    m, d, torque = twin.model, twin.data, np.zeros(twin.model.nv)
    c0 = time.process_time()
    for _ in range(repeats):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_rne(m, d, 0, torque)
        mujoco.mj_kinematics(m, d)
    return (time.process_time() - c0) / repeats * 1e6


def _child(n: int, args: argparse.Namespace) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "fleetcal.bench.cell", "--child", str(n)]
    cmd += ["--steps", str(args.steps), "--warmup", str(args.warmup)]
    cmd += ["--episodes", str(args.episodes)]
    if args.no_pettingzoo:
        cmd.append("--no-pettingzoo")
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"bench cell child ({n} robots) failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure_all(n: int, steps: int, warmup: int, n_episodes: int, pettingzoo: bool) -> dict:
    """Every figure of one robot count (see the module docstring), in this process."""
    from fleetcal.bench.cell_episodes import episodes, pettingzoo_rate

    row = {"robots": n, "step": {}, "episodes": {}}
    for mode in ("warm", "cold"):
        row["step"][mode] = measure(n, steps, warmup, mode == "cold")
        row["episodes"][mode] = episodes(n, n_episodes, mode == "cold", EPISODE_ITERATIONS)
        ep, st = row["episodes"][mode], row["step"][mode]
        ep["vs_step_only"] = ep["agent_steps_per_cpu_s"] / st["agent_steps_per_cpu_s"]
    row["pettingzoo"] = pettingzoo_rate(n, EPISODE_ITERATIONS) if pettingzoo else None
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def _table(rows: list[dict], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title)
    cols = ("robots", "step warm /s", "per CPU-s", "step cold /s", "per CPU-s",
            "episodes warm /CPU-s", "episodes cold /CPU-s", "ep/step warm", "ep/step cold",
            "reset ms", "reset % cold", "PettingZoo turns/s (CPU-s)", "FCL % cold",
            "MuJoCo us/arm (cap /s)", "skip/step", "occl/step", "peak MB")  # fmt: skip
    for col in cols:
        t.add_column(col, justify="right")
    for r in rows:
        w, c = r["step"]["warm"], r["step"]["cold"]
        ew, ec = r["episodes"]["warm"], r["episodes"]["cold"]
        pz = r["pettingzoo"]
        t.add_row(
            str(r["robots"]),
            f"{w['agent_steps_per_s']:,.0f}",
            f"{w['agent_steps_per_cpu_s']:,.0f}",
            f"{c['agent_steps_per_s']:,.0f}",
            f"{c['agent_steps_per_cpu_s']:,.0f}",
            f"{ew['agent_steps_per_cpu_s']:,.0f}",
            f"{ec['agent_steps_per_cpu_s']:,.0f}",
            f"{ew['vs_step_only']:.2f}",
            f"{ec['vs_step_only']:.2f}",
            f"{ec['reset_cpu_ms']:.1f}",
            f"{100 * ec['reset_share']:.0f}",
            "-" if pz is None else f"{pz['turns_per_s']:,.0f} ({pz['turns_per_cpu_s']:,.0f})",
            f"{100 * c['share']['fcl']:.0f}",
            f"{c['mujoco_us_per_arm_step']:.1f} ({1e6 / c['mujoco_us_per_arm_step']:,.0f})",
            f"{c['skipped_collision_per_step']:.2f}",
            f"{c['lost_occlusion_per_step']:.2f}",
            f"{r['peak_rss_mb']:.0f}",
        )
    Console(width=200).print(t)


def _plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["robots"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for mode, mark in (("warm", "o-"), ("cold", "s-")):
        rate = [r["step"][mode]["agent_steps_per_cpu_s"] for r in rows]
        ax1.plot(n, rate, mark, label=f"step-only, {mode}")
        rate = [r["episodes"][mode]["agent_steps_per_cpu_s"] for r in rows]
        ax1.plot(n, rate, mark.replace("-", "--"), label=f"episodes, {mode}")
    ax1.set_xscale("log", base=2)
    ax1.set_yscale("log")
    ax1.set_xlabel("arms per cell")
    ax1.set_title("agent-steps per CPU-s, one core")
    ax1.legend(fontsize=8)
    bottom = np.zeros(len(rows))
    for k in STAGES:
        v = np.array([r["step"]["cold"]["share"][k] for r in rows]) * 100
        ax2.bar([str(x) for x in n], v, bottom=bottom, label=k)
        bottom += v
    ax2.set_xlabel("arms per cell")
    ax2.set_ylabel("% of step time")
    ax2.set_title("where a cold step's time goes")
    ax2.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args: argparse.Namespace) -> int:
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import at_least, int_list, output_dir
    from fleetcal.experiments.provenance import stamp

    counts = int_list(args.robots, "--robots")
    at_least(args.steps, "--steps")
    at_least(args.warmup, "--warmup", 0)
    at_least(args.episodes, "--episodes")
    if max(counts) > MAX_ROBOTS:
        raise ConfigError(None, "--robots", f"at most {MAX_ROBOTS} arms a cell (got {max(counts)})")
    out = output_dir(Path(args.out), "--out")
    rows = []
    for n in counts:
        rows.append(_child(n, args))
        r = rows[-1]
        arms = "1 robot" if n == 1 else f"{n} robots"
        print(
            f"  {arms}: step-only {r['step']['warm']['agent_steps_per_cpu_s']:,.0f} warm / "
            f"{r['step']['cold']['agent_steps_per_cpu_s']:,.0f} cold, episodes "
            f"{r['episodes']['cold']['agent_steps_per_cpu_s']:,.0f} cold agent-steps per CPU-s",
            flush=True,
        )
    st = stamp()
    title = (
        f"fleetcal bench cell, commit {st['git_commit'][:12]} on {st['machine']['processor']} "
        f"({os.cpu_count()} cores)"
    )
    _table(rows, title)
    config = {
        "steps": args.steps,
        "warmup": args.warmup,
        "episodes": args.episodes,
        "episode_iterations": EPISODE_ITERATIONS,
        "cell": "grid_cell: ur5, 1.3 m spacing, 8 measured + 8 validation poses",
    }
    (out / "bench_cell.json").write_text(
        json.dumps({"rows": rows, "config": config, **st}, indent=1)
    )
    _plot(rows, out / "bench_cell.png", title)
    print(f"written: {out / 'bench_cell.json'} and .png")
    return 0


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robots",
        default=DEFAULT_ROBOTS,
        help=f"comma list of arm counts (default {DEFAULT_ROBOTS})",
    )
    p.add_argument(
        "--out", type=Path, default=Path("runs/bench"), help="folder for JSON and PNG (runs/bench)"
    )
    p.add_argument(
        "--steps", type=int, default=100, help="timed steps per count and mode (default 100)"
    )
    p.add_argument("--warmup", type=int, default=30, help="untimed steps first (default 30)")
    p.add_argument(
        "--episodes", type=int, default=5, help="timed episodes per count and mode (default 5)"
    )
    p.add_argument("--no-pettingzoo", action="store_true", help="skip performance_benchmark")


def add_bench_cell(bench_subparsers: argparse._SubParsersAction) -> None:
    p = bench_subparsers.add_parser("cell", help="multi-agent cell throughput vs arm count")
    _arguments(p)
    p.set_defaults(func=main)


def _child_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--child", type=int, required=True)
    _arguments(p)
    a = p.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(json.dumps(measure_all(a.child, a.steps, a.warmup, a.episodes, not a.no_pettingzoo)))
    return 0


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
