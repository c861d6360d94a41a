"""Export the deployed actor to ONNX with a dynamic batch axis.

rsl-rl's own exporter fixes the input at [1, obs]; a cell controller decides for all its arms
at once, so here the first axis is symbolic (`batch`): one file serves 1 or 64 arms. The graph
is the deterministic actor of policy_checkpoint (normaliser + MLP, the action mean).
"""

from __future__ import annotations

from pathlib import Path

import torch

from fleetcal.cells.steered_mdp import OBS_DIM
from fleetcal.policies.policy_checkpoint import load_actor

INPUT, OUTPUT = "obs", "action"


def export_onnx(checkpoint: str | Path, out: str | Path) -> Path:
    """Write `out` (.onnx) from a fleetcal policy checkpoint; returns the path."""
    policy, _ = load_actor(checkpoint)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(2, OBS_DIM)
    torch.onnx.export(
        policy,
        (dummy,),
        str(out),
        input_names=[INPUT],
        output_names=[OUTPUT],
        dynamic_axes={INPUT: {0: "batch"}, OUTPUT: {0: "batch"}},
        opset_version=18,
        dynamo=False,
    )
    return out
