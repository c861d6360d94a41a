"""An rsl-rl actor whose action is a learnt, state-dependent gain on the Gauss-Newton step.

mean_i = (base_gain + max_delta * tanh(mlp(normalised obs)_i)) * step_i * mask_i, with step_i
the observation's damped GN step of slot i in trust-region units. The bound keeps the gain in
a stable range (0.1-0.9 by default) whatever the input: an unbounded correction made the first
trained policies overshoot and diverge on 1 of 20 held-out IRB120 worlds.

Why not a plain MLP: the calibration update is an integrator, x_{k+1} = x_k + trust * a_k, so
any bias in a plain MLP's output at step ~ 0 walks the estimate away every iteration (the warm-
started plain MLP ended 2-3x worse than the teacher it imitated). Here a zero step gives a zero
action by construction, the policy at initialisation is exactly the iterative-Jacobian update
with gain `base_gain` (last layer zeroed), and PPO learns when to trust the step more or less
(early vs late, noisy vs clean residuals, payload, temperature).

Exploration lives in gain space too: with RelativeGaussianDistribution the action noise of
slot i is std_i * |step_i|, so a late, small step is explored as gently as an early, large one
and PPO's KL between updates measures changes of gain, not of raw step size (with a constant
std the KL limit froze the learning rate at its floor and the noise drowned the small steps).

Plugs into rsl-rl through its own extension points: `class_name:
fleetcal.policies.gain_actor:GainMLPModel` in the runner config's `actor` section, and
`fleetcal.policies.gain_actor:RelativeGaussianDistribution` as its `distribution_cfg`.
"""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import HiddenState
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict
from torch import nn
from torch.distributions import Normal

from fleetcal.cells.calibration_mdp import P_MAX


def bounded_delta(mlp_out: torch.Tensor, max_delta: float) -> torch.Tensor:
    """Gain correction max_delta * tanh(out): the gain stays in base +- max_delta."""
    return max_delta * torch.tanh(mlp_out) if max_delta > 0 else mlp_out


def gain_action(
    gain_delta: torch.Tensor, policy_obs: torch.Tensor, base_gain: float
) -> torch.Tensor:
    """(base_gain + delta) * GN step * mask, all (B, P_MAX)."""
    step = policy_obs[..., :P_MAX]
    mask = policy_obs[..., 2 * P_MAX : 3 * P_MAX]
    return (base_gain + gain_delta) * step * mask


class RelativeGaussianDistribution(GaussianDistribution):
    """Gaussian with std = learnt std x scale + min_std per slot; the actor sets the scale."""

    def __init__(self, output_dim: int, min_std: float = 1e-4, **kwargs) -> None:
        super().__init__(output_dim, **kwargs)
        self.min_std = float(min_std)
        self.scale: torch.Tensor | None = None

    def update(self, mlp_output: torch.Tensor) -> None:
        super().update(mlp_output)
        base = self._distribution.stddev  # type: ignore[union-attr]
        scale = torch.ones_like(mlp_output) if self.scale is None else self.scale
        self._distribution = Normal(mlp_output, base * scale + self.min_std)


class GainMLPModel(MLPModel):
    """MLPModel whose MLP outputs a per-slot gain correction (see module docstring)."""

    def __init__(
        self,
        *args,
        base_gain: float = 0.5,
        max_delta: float = 0.4,
        policy_group: str = "policy",
        **kwargs,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.base_gain = float(base_gain)
        self.max_delta = float(max_delta)
        self.policy_group = policy_group
        last = self.mlp[-1]
        assert isinstance(last, nn.Linear)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)

    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        obs = unpad_trajectories(obs, masks) if masks is not None and not self.is_recurrent else obs
        delta = bounded_delta(self.mlp(self.get_latent(obs, masks, hidden_state)), self.max_delta)
        policy_obs = obs[self.policy_group]
        mean = gain_action(delta, policy_obs, self.base_gain)
        if self.distribution is not None:
            if stochastic_output:
                if isinstance(self.distribution, RelativeGaussianDistribution):
                    step = policy_obs[..., :P_MAX] * policy_obs[..., 2 * P_MAX : 3 * P_MAX]
                    self.distribution.scale = step.abs()
                self.distribution.update(mean)
                return self.distribution.sample()
            return self.distribution.deterministic_output(mean)
        return mean
