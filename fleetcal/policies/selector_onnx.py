"""Export the bank selector to ONNX with a dynamic batch axis.

The deployed selector is numpy (selector_nets.py); a cell controller that serves many arms
from one runtime wants the same graph in a standard format. Input `features` [batch,
FEATURE_DIM] (MemoryBankCalibrator.current_features, unscaled: the standardiser is part of
the graph), output `scores` [batch, members]; the reported member is the argmax, as in
BankSelectorCalibrator.choose. A GRU selector is exported as one update: it also takes
`state` [batch, hidden] (zeros at an episode's start) and returns `next_state`, which the
caller feeds back at the arm's next update.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch

from fleetcal.policies.bank_selector import read_selector
from fleetcal.policies.memory_bank import FEATURE_DIM
from fleetcal.policies.selector_nets import RecurrentSelectorNet, net_for

INPUT, OUTPUT = "features", "scores"
STATE, NEXT_STATE = "state", "next_state"


class StandardisedSelector(torch.nn.Module):
    """The deployed net with its input standardiser folded in, as the numpy selectors: one
    update's scores, and for a GRU the state after it."""

    def __init__(self, net: torch.nn.Module, mean: torch.Tensor, std: torch.Tensor) -> None:
        super().__init__()
        self.net = net
        self.recurrent = isinstance(net, RecurrentSelectorNet)
        self.register_buffer("mean", mean.float())
        self.register_buffer("std", std.float())

    def forward(self, x: torch.Tensor, h: torch.Tensor | None = None):
        z = (x - self.mean) / self.std
        if not self.recurrent:
            return self.net(z)
        if h is None:
            h = torch.zeros(x.shape[0], self.net.hidden)
        return self.net.step(z, h)


def selector_module(checkpoint: str | Path) -> StandardisedSelector:
    """The selector in torch, weights and standardiser from `checkpoint` (checked as
    read_selector checks)."""
    data = read_selector(Path(checkpoint))
    state = data["state"]
    hidden = (state["0.weight"] if data["memory"] == "mlp" else state["enc.weight"]).shape[0]
    net = net_for(data["memory"], hidden)
    net.load_state_dict(state)
    return StandardisedSelector(net, data["feature_mean"], data["feature_std"]).eval()


def export_selector_onnx(checkpoint: str | Path, out: str | Path) -> Path:
    """Write `out` (.onnx) from a bank-selector checkpoint; returns the path."""
    net = selector_module(checkpoint)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    batch = {0: "batch"}
    if net.recurrent:
        args: tuple = (torch.zeros(2, FEATURE_DIM), torch.zeros(2, net.net.hidden))
        names = ([INPUT, STATE], [OUTPUT, NEXT_STATE])
    else:
        args, names = (torch.zeros(2, FEATURE_DIM),), ([INPUT], [OUTPUT])
    with warnings.catch_warnings():
        # the tracer's notes on nn.GRU's shape checks and a fixed-batch h0; here the state is
        # an input of dynamic batch (the tests run the file at batch 1 and 64)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", "Exporting a model to ONNX with a batch_size")
        torch.onnx.export(
            net,
            args,
            str(out),
            input_names=names[0],
            output_names=names[1],
            dynamic_axes={name: batch for name in names[0] + names[1]},
            opset_version=18,
            dynamo=False,
        )
    return out
