"""The bank selector's two nets, in torch (fit, export) and in float32 numpy (deployed).

- "mlp": the features of this update only (two tanh layers).
- "gru": the same features, encoded, through a GRU that carries what the earlier updates of
  the episode showed; the head reads the encoding and the GRU's state side by side, so the
  net can still answer from this update alone. A thermal ramp and wear look alike on one
  update and part over many (selector card).

Deployed, a selector is stepped once per update (`step`) and reset with the episode (`reset`);
the MLP's reset does nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from fleetcal.policies.memory_bank import FEATURE_DIM, N_MEMBERS

MEMORIES = ("mlp", "gru")
STD_FLOOR = 1e-3


@dataclass(frozen=True)
class Standardiser:
    """Per-feature mean and std of the training features: the parting block and the scores'
    block differ in scale by orders, and unscaled they stall the fit (selector card)."""

    mean: np.ndarray
    std: np.ndarray

    @staticmethod
    def of(X: torch.Tensor) -> Standardiser:
        std = X.std(0).clamp(min=STD_FLOOR)
        return Standardiser(X.mean(0).numpy().astype(np.float32), std.numpy().astype(np.float32))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float32) - self.mean) / self.std


def selector_net(hidden: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(FEATURE_DIM, hidden),
        nn.Tanh(),
        nn.Linear(hidden, hidden),
        nn.Tanh(),
        nn.Linear(hidden, N_MEMBERS),
    )


class RecurrentSelectorNet(nn.Module):
    """Scores (B, T, members) of feature sequences (B, T, FEATURE_DIM), standardised."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.enc = nn.Linear(FEATURE_DIM, hidden)
        self.gru = nn.GRU(hidden, hidden, batch_first=True)
        self.mid = nn.Linear(2 * hidden, hidden)
        self.head = nn.Linear(hidden, N_MEMBERS)

    def forward(self, x: torch.Tensor, h0: torch.Tensor | None = None) -> torch.Tensor:
        return self.sequence(x, h0)[0]

    def sequence(
        self, x: torch.Tensor, h0: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Scores of every step and the last state (1, B, hidden)."""
        e = torch.tanh(self.enc(x))
        g, h = self.gru(e, h0)
        return self.head(torch.tanh(self.mid(torch.cat([e, g], -1)))), h

    def step(self, x: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One update: x (B, FEATURE_DIM), h (B, hidden) -> scores (B, members), new h."""
        scores, h1 = self.sequence(x[:, None], h[None])
        return scores[:, 0], h1[0]


def net_for(memory: str, hidden: int) -> nn.Module:
    if memory not in MEMORIES:
        raise ValueError(f"selector memory {memory!r}: expected one of {list(MEMORIES)}")
    return selector_net(hidden) if memory == "mlp" else RecurrentSelectorNet(hidden)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-z))


class NumpySelector:
    """The fitted MLP in float32 numpy: one arm's choice costs a few microseconds. The
    standardiser scales the raw features first."""

    def __init__(self, state: dict[str, torch.Tensor], standardiser: Standardiser) -> None:
        self.standardiser = standardiser
        self.layers = [
            (state[f"{i}.weight"].numpy().T.copy(), state[f"{i}.bias"].numpy().copy())
            for i in (0, 2, 4)
        ]

    def reset(self) -> None:
        """No memory to clear."""

    def scores(self, x: np.ndarray) -> np.ndarray:
        h = self.standardiser.apply(x)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < len(self.layers) - 1:
                h = np.tanh(h)
        return h

    def step(self, x: np.ndarray) -> np.ndarray:
        return self.scores(x)


class NumpyRecurrentSelector:
    """RecurrentSelectorNet in float32 numpy, carrying its state between steps (one arm, or
    a batch of arms stepped together)."""

    def __init__(self, state: dict[str, torch.Tensor], standardiser: Standardiser) -> None:
        self.standardiser = standardiser
        w = {k: v.numpy().astype(np.float32) for k, v in state.items()}
        self.hidden = w["enc.weight"].shape[0]
        self.enc = (w["enc.weight"].T.copy(), w["enc.bias"])
        self.w_ih, self.b_ih = w["gru.weight_ih_l0"].T.copy(), w["gru.bias_ih_l0"]
        self.w_hh, self.b_hh = w["gru.weight_hh_l0"].T.copy(), w["gru.bias_hh_l0"]
        self.mid = (w["mid.weight"].T.copy(), w["mid.bias"])
        self.head = (w["head.weight"].T.copy(), w["head.bias"])
        self.h: np.ndarray | None = None

    def reset(self) -> None:
        self.h = None

    def step(self, x: np.ndarray) -> np.ndarray:
        """Scores of this update's features x (FEATURE_DIM,) or (B, FEATURE_DIM)."""
        z = self.standardiser.apply(x)
        e = np.tanh(z @ self.enc[0] + self.enc[1])
        h = np.zeros((*e.shape[:-1], self.hidden), np.float32) if self.h is None else self.h
        gi = e @ self.w_ih + self.b_ih  # torch's gate order: reset, update, new
        gh = h @ self.w_hh + self.b_hh
        n = self.hidden
        r = _sigmoid(gi[..., :n] + gh[..., :n])
        u = _sigmoid(gi[..., n : 2 * n] + gh[..., n : 2 * n])
        c = np.tanh(gi[..., 2 * n :] + r * gh[..., 2 * n :])
        self.h = ((1 - u) * c + u * h).astype(np.float32)
        m = np.tanh(np.concatenate([e, self.h], -1) @ self.mid[0] + self.mid[1])
        return m @ self.head[0] + self.head[1]

    def scores(self, sequence: np.ndarray) -> np.ndarray:
        """Scores (T, members) of a whole episode's features (T, FEATURE_DIM), from reset."""
        self.reset()
        out = np.stack([self.step(x) for x in np.asarray(sequence)])
        self.reset()
        return out


def deployed_selector(
    memory: str, state: dict[str, torch.Tensor], standardiser: Standardiser
) -> NumpySelector | NumpyRecurrentSelector:
    if memory == "mlp":
        return NumpySelector(state, standardiser)
    return NumpyRecurrentSelector(state, standardiser)


__all__ = [
    "MEMORIES",
    "NumpyRecurrentSelector",
    "NumpySelector",
    "RecurrentSelectorNet",
    "Standardiser",
    "deployed_selector",
    "net_for",
    "selector_net",
]
