"""What a user of the cell pays per agent-step once resets count: whole episodes, and
PettingZoo's own performance_benchmark on the AEC view of work_cell_v0.

Step-only rates (bench.cell.measure) leave out the reset that starts every episode: building
the simulation, drawing the truth, picking the pose programs, the agents' identifiable
subsets and the first, uncached collision check. Here every timed episode is a reset plus
the scenario's iterations with small random actions, after one untimed episode (compiled
kernels loaded, the layout's MuJoCo model and pose libraries built, as in any long run).
"""

from __future__ import annotations

import contextlib
import io
import re
import time

import numpy as np


def episodes(n_robots: int, count: int, cold: bool, iterations: int, seed: int = 0) -> dict:
    """`count` timed episodes of the grid cell: agent-steps/s resets included (wall and per
    CPU-s) and the reset time (median, CPU ms). cold: FCL memo off."""
    from fleetcal.cells.calibration_cell import CalibrationCell
    from fleetcal.cells.calibration_mdp import P_MAX
    from fleetcal.cells.cell_layouts import grid_cell

    cell = CalibrationCell(grid_cell(n_robots, iterations=iterations))
    if cell.workspace is not None and cold:
        cell.workspace._cache_entries = 0
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-0.1, 0.1, (iterations, n_robots, P_MAX))

    def play() -> float:
        c0 = time.process_time()
        cell.reset()
        reset_cpu = time.process_time() - c0
        for a in acts:
            cell.step(a)
        return reset_cpu

    play()
    resets = []
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(count):
        resets.append(play())
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    agent_steps = count * iterations * n_robots
    return {
        "episodes": count,
        "iterations": iterations,
        "agent_steps_per_s": agent_steps / wall,
        "agent_steps_per_cpu_s": agent_steps / cpu,
        "reset_cpu_ms": float(np.median(resets)) * 1e3,
        "reset_share": float(np.sum(resets)) / cpu,
    }


def pettingzoo_rate(n_robots: int, iterations: int) -> dict:
    """pettingzoo.test.performance_benchmark (5 s of random actions through the AEC API,
    resets included) on the grid cell: its turns/s (= agent-steps/s) and cycles/s (wall
    clock, its own timer), and turns per CPU-s (its turns over this process's CPU time)."""
    from pettingzoo.test import performance_benchmark

    from fleetcal.cells import work_cell_v0
    from fleetcal.cells.cell_layouts import grid_cell

    env = work_cell_v0.env(grid_cell(n_robots, iterations=iterations))
    env.reset(seed=0)  # one untimed episode's start: kernels and libraries ready
    buf = io.StringIO()
    t0, c0 = time.perf_counter(), time.process_time()
    with contextlib.redirect_stdout(buf):
        performance_benchmark(env)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    text = buf.getvalue()
    turns = re.search(r"([0-9.eE+-]+) turns per second", text)
    cycles = re.search(r"([0-9.eE+-]+) cycles per second", text)
    if turns is None or cycles is None:
        raise RuntimeError(f"unexpected performance_benchmark output: {text[-300:]!r}")
    rate = float(turns.group(1))
    return {
        "turns_per_s": rate,
        "cycles_per_s": float(cycles.group(1)),
        "turns_per_cpu_s": rate * wall / cpu,  # its turns (rate x its ~wall) over CPU time
    }
