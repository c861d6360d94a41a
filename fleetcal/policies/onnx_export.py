"""Export the deployed actor to ONNX with a dynamic batch axis.

rsl-rl's own exporter fixes the input at [1, obs]; a cell controller decides for all its arms
at once, so here the first axis is symbolic (`batch`): one file serves 1 or 64 arms. The graph
is the deterministic actor of policy_checkpoint (normaliser + MLP, the action mean). A
recurrent actor's graph also takes and returns the GRU state (`h_in`, `h_out`, shape
[layers, batch, hidden]); the caller keeps it per arm and starts each episode at zero.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch

from fleetcal.cells.steered_mdp import OBS_DIM
from fleetcal.policies.policy_checkpoint import load_actor

INPUT, OUTPUT = "obs", "action"
STATE_IN, STATE_OUT = "h_in", "h_out"


def export_onnx(checkpoint: str | Path, out: str | Path) -> Path:
    """Write `out` (.onnx) from a fleetcal policy checkpoint; returns the path."""
    policy, _ = load_actor(checkpoint)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(2, OBS_DIM)
    if policy.recurrent:
        args: tuple = (dummy, policy.initial_state(2))
        names_in, names_out = [INPUT, STATE_IN], [OUTPUT, STATE_OUT]
        axes = {INPUT: {0: "batch"}, OUTPUT: {0: "batch"}}
        axes |= {STATE_IN: {1: "batch"}, STATE_OUT: {1: "batch"}}
    else:
        args, names_in, names_out = (dummy,), [INPUT], [OUTPUT]
        axes = {INPUT: {0: "batch"}, OUTPUT: {0: "batch"}}
    with warnings.catch_warnings():
        # the tracer's note on a GRU's fixed-batch h0: here the state is an input of dynamic
        # batch, as the selector's export has it (tests run both files at batch 1 and 64)
        warnings.filterwarnings("ignore", "Exporting a model to ONNX with a batch_size")
        torch.onnx.export(
            policy,
            args,
            str(out),
            input_names=names_in,
            output_names=names_out,
            dynamic_axes=axes,
            opset_version=18,
            dynamo=False,
        )
    return out
