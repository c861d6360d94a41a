"""Export the bank selector to ONNX with a dynamic batch axis.

The deployed selector is a numpy MLP (bank_selector.NumpySelector); a cell controller that
serves many arms from one runtime wants the same graph in a standard format. Input
`features` [batch, FEATURE_DIM] (MemoryBankCalibrator.current_features, unscaled: the
standardiser is part of the graph), output `scores` [batch, members]; the reported member is
the argmax, as in BankSelectorCalibrator.choose.
"""

from __future__ import annotations

from pathlib import Path

import torch

from fleetcal.policies.bank_selector import read_selector, selector_net
from fleetcal.policies.memory_bank import FEATURE_DIM

INPUT, OUTPUT = "features", "scores"


class StandardisedSelector(torch.nn.Module):
    """The deployed net with its input standardiser folded in, as NumpySelector.scores."""

    def __init__(self, net: torch.nn.Sequential, mean: torch.Tensor, std: torch.Tensor) -> None:
        super().__init__()
        self.net = net
        self.register_buffer("mean", mean.float())
        self.register_buffer("std", std.float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.std)


def selector_module(checkpoint: str | Path) -> StandardisedSelector:
    """The selector in torch, weights and standardiser from `checkpoint` (checked as
    read_selector checks)."""
    data = read_selector(Path(checkpoint))
    net = selector_net(data["state"]["0.weight"].shape[0])
    net.load_state_dict(data["state"])
    return StandardisedSelector(net, data["feature_mean"], data["feature_std"]).eval()


def export_selector_onnx(checkpoint: str | Path, out: str | Path) -> Path:
    """Write `out` (.onnx) from a bank-selector checkpoint; returns the path."""
    net = selector_module(checkpoint)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        net,
        (torch.zeros(2, FEATURE_DIM),),
        str(out),
        input_names=[INPUT],
        output_names=[OUTPUT],
        dynamic_axes={INPUT: {0: "batch"}, OUTPUT: {0: "batch"}},
        opset_version=18,
        dynamo=False,
    )
    return out
