"""The bank selector's costs for `fleetcal bench policy`.

1. Decision latency per robot, p50/p99, at batch 1 and 64: the numpy net rl_bank deploys,
   the same net in torch, and the exported ONNX file in onnxruntime (a GRU's one update,
   its state carried from the call before).
2. One arm's full rl_bank update at batch 1 (four filters scored and updated, features, the
   decision) on real batches of a UR5 episode, beside mhe_bank's (the same without the net).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.policies.bank_selector import BankSelectorCalibrator, load_selector
from fleetcal.policies.memory_bank import FEATURE_DIM, MemoryBankCalibrator
from fleetcal.policies.problem import problem_for
from fleetcal.policies.selector_onnx import INPUT, STATE, selector_module


def percentiles_us(samples_s: list[float], per: int) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6 / per
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99))}


def timed(fn, reps: int) -> list[float]:
    """Seconds per call of fn over reps calls, after 50 warm-up calls."""
    for _ in range(50):
        fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return ts


def selector_decision_latency(checkpoint: Path, onnx_path: Path, reps: int) -> dict[str, dict]:
    import onnxruntime as ort

    numpy_net, _ = load_selector(checkpoint)
    torch_net = selector_module(checkpoint)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    out: dict[str, dict] = {}
    for batch in (1, 64):
        x = rng.standard_normal((batch, FEATURE_DIM)).astype(np.float32)
        numpy_net.reset()
        cases = (
            ("numpy", lambda x=x: numpy_net.step(x).argmax(1)),
            ("torch", _torch_decision(torch_net, x)),
            ("onnxruntime", _onnx_decision(sess, x, torch_net)),
        )
        with torch.inference_mode():
            for name, fn in cases:
                out[f"{name}_batch{batch}"] = percentiles_us(timed(fn, reps), batch)
    return out


def _torch_decision(net, x: np.ndarray):
    xt = torch.from_numpy(x)
    if not net.recurrent:
        return lambda: net(xt).argmax(1)
    h = [torch.zeros(len(x), net.net.hidden)]

    def step():
        scores, h[0] = net(xt, h[0])
        return scores.argmax(1)

    return step


def _onnx_decision(sess, x: np.ndarray, net):
    if not net.recurrent:
        return lambda: sess.run(None, {INPUT: x})[0].argmax(1)
    h = [np.zeros((len(x), net.net.hidden), np.float32)]

    def step():
        scores, h[0] = sess.run(None, {INPUT: x, STATE: h[0]})
        return scores.argmax(1)

    return step


def bank_update_latency(
    scenario_text: str, checkpoint: Path, iterations: int, warmup: int = 5
) -> dict[str, dict]:
    """p50/p99 of one arm's update for rl_bank and mhe_bank on the same batches."""
    loaded = scenario_from_text(scenario_text)
    sim = CellSimulation(loaded, 0, None)
    cals = {"rl_bank": BankSelectorCalibrator(str(checkpoint)), "mhe_bank": MemoryBankCalibrator()}
    for c in cals.values():
        c.reset(problem_for(sim, 0))
    ts: dict[str, list[float]] = {k: [] for k in cals}
    for _ in range(iterations):
        out = sim.step()
        ctx = contexts_for(sim, out)[0]
        for name, c in cals.items():
            t0 = time.perf_counter()
            c.update(out.batches[0], ctx)
            ts[name].append(time.perf_counter() - t0)
    return {name: percentiles_us(t[warmup:], 1) for name, t in ts.items()}
