"""Training-env steps against the cell count K: agent-steps per CPU-second of SteeredCells
(the rsl-rl adapter's world) and the shares spent in the K cell simulations, which run one
after another, and in the filters, which update every row in one batched call.

Each K uses today's training config with K one-arm cells (random training regimes, the
shipped estimator), in this process, BLAS threads as set by the caller:

    OPENBLAS_NUM_THREADS=1 python tools/steered_cells_rate.py --cells 1,4,16,32
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import numpy as np


def measure(cells: int, steps: int, warmup: int, seed: int = 0) -> dict:
    """One cell count: agent-steps per CPU-s and where a step's CPU time goes."""
    import fleetcal.cells.cell_sim as cell_sim
    import fleetcal.cells.steered_ekf as steered_ekf
    from fleetcal.bench.cell import timed
    from fleetcal.policies import training

    cfg = copy.deepcopy(training.load_train_config(None))
    cfg["training"]["arms_per_cell"] = [1] * cells
    env = training.make_env(cfg, seed)
    world = env.cells
    rng = np.random.default_rng(seed)

    def act() -> np.ndarray:
        return rng.normal(0.0, 0.3, (world.R, env.num_actions))

    for _ in range(warmup):
        world.step(act())
    spent = {"sims": 0.0, "filter": 0.0}
    sim_step, update = cell_sim.CellSimulation.step, steered_ekf.SteeredEKF.update
    cell_sim.CellSimulation.step = timed(sim_step, spent, "sims", time.process_time)
    steered_ekf.SteeredEKF.update = timed(update, spent, "filter", time.process_time)
    try:
        actions = [act() for _ in range(steps)]
        c0 = time.process_time()
        for a in actions:
            world.step(a)
        cpu = time.process_time() - c0
    finally:
        cell_sim.CellSimulation.step, steered_ekf.SteeredEKF.update = sim_step, update
    return {
        "cells": cells,
        "rows": world.R,
        "steps": steps,
        "agent_steps_per_cpu_s": steps * world.R / cpu,
        "step_ms": cpu / steps * 1e3,
        "sims_share": spent["sims"] / cpu,
        "filter_share": spent["filter"] / cpu,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cells", default="1,4,16,32", help="comma list of K (default 1,4,16,32)")
    p.add_argument("--steps", type=int, default=60, help="timed env steps per K (default 60)")
    p.add_argument("--warmup", type=int, default=30, help="untimed steps first (default 30)")
    a = p.parse_args()
    try:
        counts = [int(k) for k in a.cells.split(",")]
    except ValueError:
        raise SystemExit(f"--cells: expected a comma list of integers, got {a.cells!r}") from None
    if min(counts) < 1 or a.steps < 1 or a.warmup < 0:
        raise SystemExit("--cells and --steps must be >= 1, --warmup >= 0")
    print(f"{'K':>4} {'agent-steps/CPU-s':>18} {'ms/step':>8} {'sims':>6} {'filter':>7}")
    for k in counts:
        r = measure(k, a.steps, a.warmup)
        print(
            f"{k:>4} {r['agent_steps_per_cpu_s']:>18,.0f} {r['step_ms']:>8.2f}"
            f" {r['sims_share']:>6.0%} {r['filter_share']:>7.0%}"
        )
        print(json.dumps(r))


if __name__ == "__main__":
    main()
