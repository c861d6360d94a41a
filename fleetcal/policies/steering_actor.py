"""rsl-rl actors whose mean action starts at exactly zero: the default EKF.

The action steers the EKF (steered_mdp), and zero is the untouched filter, so zeroing the last
layer makes the initial policy *be* the strongest classic; PPO then departs only where that
pays. Plugs into rsl-rl through its own extension point: `class_name:
fleetcal.policies.steering_actor:SteeringMLPModel` in the runner
config's `actor` section. SteeringRNNModel is the recurrent variant (a GRU in front of the
MLP head), for the memory comparison in the model card.
"""

from __future__ import annotations

from rsl_rl.models import MLPModel, RNNModel
from torch import nn


def linear_layers(mlp: nn.Module) -> list[nn.Linear]:
    """The MLP's linear layers, input first."""
    return [m for m in mlp.modules() if isinstance(m, nn.Linear)]


def zero_last_layer(mlp: nn.Module) -> None:
    last = linear_layers(mlp)[-1]
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)


class SteeringMLPModel(MLPModel):
    """rsl-rl MLPModel with a zeroed output layer (mean action 0 at initialisation)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        zero_last_layer(self.mlp)


class SteeringRNNModel(RNNModel):
    """rsl-rl RNNModel (GRU or LSTM, then an MLP head) with a zeroed output layer."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        zero_last_layer(self.mlp)
