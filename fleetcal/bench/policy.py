"""`fleetcal bench policy`: the learned calibrator's costs, printed and saved as JSON.

1. Decision latency per robot, p50/p99: the actor alone in torch and in onnxruntime (the
   exported file, dynamic batch) at batch 1 and batch 64 (per robot = call time / batch).
   The same for rl_bank's selector (bench/selector.py), numpy as deployed, torch, onnxruntime.
2. The full update at batch 1: one arm's RLCalibrator.update (steered EKF + features + policy)
   on real batches of a UR5 episode, p50/p99; and rl_bank's and mhe_bank's.
3. Training env throughput against K cells: agent-steps/s of the batched env (one filter call
   across every arm of K cells) and of K one-cell envs stepped one after another, steady state
   with zero actions (world builds at episode resets, ~0.4 s each, and the policy excluded).
Timings share the CPU with whatever else runs; ratios within one run are the robust part.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

import numpy as np
import torch

from fleetcal.bench.selector import (
    bank_update_latency,
    percentiles_us,
    selector_decision_latency,
    timed,
)
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM, WINDOW_ACTION_DIM
from fleetcal.experiments.provenance import stamp
from fleetcal.policies.bank_selector import shipped_selector
from fleetcal.policies.onnx_export import INPUT, STATE_IN, export_onnx
from fleetcal.policies.policy_checkpoint import load_actor, shipped_checkpoint
from fleetcal.policies.problem import problem_for
from fleetcal.policies.regimes import FixedWorld
from fleetcal.policies.rl_calibrator import RLCalibrator
from fleetcal.policies.selector_onnx import export_selector_onnx

UPDATE_WARMUP = 5  # first updates not timed (caches, first calls)
UPDATE_ITERATIONS = 200  # the update scenario's iterations: --updates' most

UPDATE_SCENARIO = """
name: bench_policy
seed: 3
iterations: ITERATIONS
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, per_iteration: 8, count: 64}
validation: {count: 5, iso_cycles: 2}
""".replace("ITERATIONS", str(UPDATE_ITERATIONS))


def decision_latency(checkpoint: Path, onnx_path: Path, reps: int) -> dict[str, dict]:
    import onnxruntime as ort

    policy, _ = load_actor(checkpoint)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    out: dict[str, dict] = {}
    torch.set_num_threads(1)
    for batch in (1, 64):
        x = rng.standard_normal((batch, OBS_DIM)).astype(np.float32)
        xt = torch.from_numpy(x)
        if policy.recurrent:  # one decision from a fresh episode's zero state, per arm
            h = policy.initial_state(batch)
            feed = {INPUT: x, STATE_IN: h.numpy()}
            torch_fn = functools.partial(policy, xt, h)
        else:
            feed, torch_fn = {INPUT: x}, functools.partial(policy, xt)
        for name, fn in (
            ("torch", torch_fn),
            ("onnxruntime", functools.partial(sess.run, None, feed)),
        ):
            with torch.inference_mode():
                out[f"{name}_batch{batch}"] = percentiles_us(timed(fn, reps), batch)
    return out


def update_latency(checkpoint: Path, iterations: int) -> dict[str, float]:
    loaded = scenario_from_text(UPDATE_SCENARIO)
    sim = CellSimulation(loaded, 0, None)
    cal = RLCalibrator(str(checkpoint))
    cal.reset(problem_for(sim, 0))
    ts = []
    for _ in range(iterations):
        out = sim.step()
        ctx = contexts_for(sim, out)[0]
        t0 = time.perf_counter()
        cal.update(out.batches[0], ctx)
        ts.append(time.perf_counter() - t0)
    return percentiles_us(ts[UPDATE_WARMUP:], 1)


STEADY = """
name: bench_env
seed: 5
iterations: 100000
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.5, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.5, 0.0]}}
poses: {program: grid, per_iteration: 8, count: 64}
validation: {count: 12, iso_cycles: 2}
"""


def env_throughput(
    ks: list[int], steps: int, estimator: str = "mhe_elastic"
) -> list[dict[str, float]]:
    """Steady-state agent-steps/s (no world is rebuilt inside the timed window) of K two-arm
    cells: one SteeredCells (one filter call across all 2K arms per step) against K separate
    one-cell envs stepped one after another (K filter calls); estimator: the filter the
    checkpoint steers."""
    tuning, elastic = ESTIMATORS[estimator]
    dim = WINDOW_ACTION_DIM if tuning.window else ACTION_DIM
    world = FixedWorld(scenario_from_text(STEADY))
    rows = []
    for k in ks:
        batched = SteeredCells(world, [2] * k, 77_000_000, tuning=tuning, elastic=elastic)
        singles = [
            SteeredCells(world, [2], 77_000_000 + c, tuning=tuning, elastic=elastic)
            for c in range(k)
        ]
        zero = np.zeros((2 * k, dim))
        t0 = time.perf_counter()
        for _ in range(steps):
            batched.step(zero)
        t_batched = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(steps):
            for env in singles:
                env.step(zero[:2])
        t_seq = time.perf_counter() - t0
        n = 2 * k * steps
        rows.append(
            {
                "cells": k,
                "arms": 2 * k,
                "batched_agent_steps_per_s": n / t_batched,
                "sequential_agent_steps_per_s": n / t_seq,
            }
        )
    return rows


def _check_files(args: argparse.Namespace) -> None:
    """A given file that is not a usable policy or selector: one line, before any timing."""
    from fleetcal.cells.errors import ConfigError
    from fleetcal.policies.checkpoint_check import unusable_reason

    given = (("--checkpoint", "rl", args.checkpoint), ("--selector", "rl_bank", args.selector))
    for flag, kind, path in given:
        why = None if path is None else unusable_reason(kind, path)
        if why is not None:
            raise ConfigError(path, flag, why)


def _check_counts(args: argparse.Namespace) -> list[int]:
    """Every count checked before any file is written; the cell counts, parsed."""
    from fleetcal.cells.errors import ConfigError
    from fleetcal.cells.option_values import at_least, int_list

    at_least(args.reps, "--reps", 1)
    at_least(args.env_steps, "--env-steps", 1)
    if not UPDATE_WARMUP < args.updates <= UPDATE_ITERATIONS:
        why = f"expected {UPDATE_WARMUP + 1}-{UPDATE_ITERATIONS}: the first {UPDATE_WARMUP}"
        why += f" are not timed, and the update scenario has {UPDATE_ITERATIONS} iterations"
        raise ConfigError(None, "--updates", f"{why} (got {args.updates})")
    return int_list(args.cells, "--cells")


def main_from_args(args: argparse.Namespace) -> int:
    from fleetcal.cells.option_values import output_dir

    _check_files(args)
    cells = _check_counts(args)
    ckpt = args.checkpoint or shipped_checkpoint()
    output_dir(args.out, "--out")
    selector = args.selector or shipped_selector()
    onnx_path = export_onnx(ckpt, args.out / "policy.onnx")
    report = {
        "provenance": stamp(),
        "checkpoint": str(ckpt),
        "decision": decision_latency(ckpt, onnx_path, args.reps),
        "update_batch1": update_latency(ckpt, args.updates),
        "selector_decision": selector_decision_latency(
            selector, export_selector_onnx(selector, args.out / "bank_selector.onnx"), args.reps
        ),
        "bank_update_batch1": bank_update_latency(
            UPDATE_SCENARIO, selector, args.updates, UPDATE_WARMUP
        ),
        "env": env_throughput(
            cells,
            args.env_steps,
            str(load_actor(ckpt)[1].get("estimator", "ekf")),
        ),
    }
    for case, v in report["decision"].items():
        print(f"decision {case:<20} p50 {v['p50_us']:8.2f} us/robot  p99 {v['p99_us']:8.2f} us")
    u = report["update_batch1"]
    estimator = str(load_actor(ckpt)[1].get("estimator", "ekf"))
    print(
        f"full update ({estimator} + policy), batch 1: p50 {u['p50_us'] / 1e3:.3f} ms, "
        f"p99 {u['p99_us'] / 1e3:.3f} ms"
    )
    for case, v in report["selector_decision"].items():
        print(f"selector {case:<20} p50 {v['p50_us']:8.2f} us/robot  p99 {v['p99_us']:8.2f} us")
    for name, v in report["bank_update_batch1"].items():
        print(
            f"full update ({name}), batch 1: p50 {v['p50_us'] / 1e3:.3f} ms, "
            f"p99 {v['p99_us'] / 1e3:.3f} ms"
        )
    for r in report["env"]:
        print(
            f"env K={r['cells']:>3} cells ({r['arms']:>3} arms): batched "
            f"{r['batched_agent_steps_per_s']:7.0f} agent-steps/s, one cell at a time "
            f"{r['sequential_agent_steps_per_s']:7.0f}"
        )
    (args.out / "bench_policy.json").write_text(json.dumps(report, indent=1))
    print(
        f"wrote {args.out / 'bench_policy.json'} (and the ONNX files it timed, "
        f"{onnx_path.name} and bank_selector.onnx)"
    )
    return 0
