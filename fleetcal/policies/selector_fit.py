"""Fitting the bank selector on recorded bank episodes (bank_selector.bank_episode).

The objective is the expected cost under the net's softmax, each update's costs divided by
the reference member's (so every update weighs alike, as E_T ratios do) and clipped at
COST_CLIP. The MLP ("mlp") is fitted on the updates shuffled as rows; the GRU ("gru") on whole
arm-episodes, padded to the longest and masked, so its state sees each episode in order.
The objective has poor local optima (a fit that nearly always reports the reference member,
selector card), so the best of a few restarts by that cost on the training set is kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

import numpy as np
import torch
from torch import nn

from fleetcal.policies.memory_bank import FEATURE_DIM, REFERENCE
from fleetcal.policies.selector_nets import Standardiser, net_for

#: A relative cost above this counts as this. At 5 (version 6) the fit undervalued a burst's
#: spike: the ungated tracker reported at a burst's onset is 7-16x the reference member's
#: error for an update or two, counted 5x, and the fit learned to report it there (selector
#: card, version 7). 20 keeps a near-zero reference from dominating and counts those spikes.
COST_CLIP = 20.0
#: The training worlds' iteration periods (RegimeRanges.periods_s draws 60, 60 or 600 s; the
#: suite runs 120 and 300 s too): a ramp per update depends on the period, so the selector
#: sees all four (version 7; with the default draws the GRU lost the thermal ramps).
#: Version 12: static worlds measure 6-16 fixed points every iteration 7 times in 10 (the
#: suite's static_point scenarios), and static is drawn 2 times in 5 (selector card).
SELECTOR_REGIMES: dict[str, Any] = {
    "periods_s": (60.0, 120.0, 300.0, 600.0),
    "p_few_static": 0.7,
    "programs": ("grid", "grid", "static", "static", "trajectory"),
}
#: torch's sums depend on its thread count: fitted on one, the file is the same on every
#: machine (on two threads the same seeds gave training costs 0.9015 against 0.9019)
FIT_THREADS = 1
GRAD_CLIP = 1.0  # the GRU's: a long episode's gradient can spike through the recurrence


@dataclass(frozen=True)
class SelectorConfig:
    episodes: int = 800
    memory: str = "gru"  # selector_nets.MEMORIES; the card compares both
    hidden: int = 64
    epochs: int | None = None  # None: DEFAULT_EPOCHS of the memory
    lr: float = 1e-3
    weight_decay: float = 1e-4
    batch: int = 512  # rows per step (mlp)
    sequence_batch: int = 16  # arm-episodes per step (gru)
    seed: int = 0
    workers: int = 2
    regimes: dict[str, Any] | None = None  # RegimeRanges overrides on top of SELECTOR_REGIMES
    cost_clip: float = COST_CLIP
    restarts: int = 3
    # The bank's members take thermally compensated points (policies/thermal_compensation.py);
    # the file records it, and rl_bank deploys the bank it was trained on.
    thermal: bool = True
    # "expected": the expected cost of one member drawn from the softmax (rl_bank reported
    # its top member); "blend": the error of the softmax's blend of the members (what rl_bank
    # reports since its blended report; needs the members' error products, gru only)
    objective: str = "expected"
    # False: the cell neighbours' block is zero in training and at deployment (the ablation
    # of the neighbour statistics; the file records it)
    neighbours: bool = True
    # The members' re-solve weighs its prior under the soft-L1 loss too (EkfTuning.
    # robust_prior; version 13); the file records it and rl_bank deploys what it was trained on
    robust_prior: bool = True

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective {self.objective!r}, expected one of {list(OBJECTIVES)}")
        if self.objective == "blend" and self.memory != "gru":
            raise ValueError("objective 'blend' is fitted on arm-episodes: memory must be 'gru'")

    def fit_epochs(self) -> int:
        return self.epochs if self.epochs is not None else DEFAULT_EPOCHS[self.memory]

    def world_regimes(self) -> dict[str, Any]:
        """The RegimeRanges overrides the training worlds are drawn with."""
        return {**SELECTOR_REGIMES, **(self.regimes or {})}


DEFAULT_EPOCHS = {"mlp": 30, "gru": 100}
OBJECTIVES = ("expected", "blend")


def relative_costs(cost: np.ndarray, clip: float = COST_CLIP) -> np.ndarray:
    """Costs over the reference member's, clipped at `clip` (any leading shape)."""
    return np.minimum(cost / np.maximum(cost[..., [REFERENCE]], 1e-6), clip)


def arm_episodes(data: list[tuple]) -> list[tuple[np.ndarray, ...]]:
    """Recorded (features (A, K, F), costs (A, K, M)[, products (A, K, M, M)]) as one
    (K, F), (K, M)[, (K, M, M)] tuple per arm."""
    return [tuple(t[a] for t in d) for d in data for a in range(d[0].shape[0])]


def design(data: list[tuple], clip: float = COST_CLIP) -> tuple[torch.Tensor, torch.Tensor]:
    """Features (N, FEATURE_DIM) and clipped relative costs (N, M) of recorded episodes."""
    X = torch.tensor(np.concatenate([d[0].reshape(-1, FEATURE_DIM) for d in data]))
    rel = [relative_costs(d[1], clip).reshape(-1, d[1].shape[-1]) for d in data]
    return X, torch.tensor(np.concatenate(rel), dtype=torch.float32)


def padded(
    data: list[tuple], standardiser: Standardiser, clip: float = COST_CLIP
) -> tuple[torch.Tensor, ...]:
    """Standardised features (S, T, F), relative costs (S, T, M) and a mask (S, T) with one
    row per arm-episode, T the longest; and, where the data hold the members' error
    products, those over the reference member's squared cost (S, T, M, M)."""
    arms = arm_episodes(data)
    T = max(a[0].shape[0] for a in arms)
    M = arms[0][1].shape[1]
    X = np.zeros((len(arms), T, FEATURE_DIM), np.float32)
    C = np.zeros((len(arms), T, M), np.float32)
    mask = np.zeros((len(arms), T), np.float32)
    gram = len(arms[0]) == 3
    G = np.zeros((len(arms), T, M, M), np.float32) if gram else None
    for i, a in enumerate(arms):
        x, c = a[0], a[1]
        X[i, : len(x)] = standardiser.apply(x)
        C[i, : len(x)] = relative_costs(c, clip)
        mask[i, : len(x)] = 1.0
        if G is not None:
            ref = np.maximum(c[:, REFERENCE], 1e-6)
            G[i, : len(x)] = a[2] / (ref**2)[:, None, None]
    out = (torch.from_numpy(X), torch.from_numpy(C), torch.from_numpy(mask))
    return out if G is None else (*out, torch.from_numpy(G))


def expected_cost(
    net: nn.Module,
    X: torch.Tensor,
    C: torch.Tensor,
    mask: torch.Tensor | None = None,
    G: torch.Tensor | None = None,
    clip: float = COST_CLIP,
) -> float:
    """The fit's objective over a whole set: mean expected relative cost under the softmax,
    or with the relative error products G the blend's relative error (over the mask's
    updates when given)."""
    with torch.no_grad():
        return float(_loss(net, X, C, mask, G, clip))


def _loss(
    net: nn.Module,
    X: torch.Tensor,
    C: torch.Tensor,
    mask: torch.Tensor | None,
    G: torch.Tensor | None = None,
    clip: float = COST_CLIP,
):
    w = torch.softmax(net(X), -1)
    if G is None:
        per_update = (w * C).sum(-1)
    else:
        # the blend's relative E_rms, sqrt(w G w); one-hot w gives C back (clipped alike)
        blend = torch.einsum("...j,...jk,...k->...", w, G, w)
        per_update = torch.clamp(torch.sqrt(torch.clamp(blend, min=1e-12)), max=clip)
    return per_update.mean() if mask is None else (per_update * mask).sum() / mask.sum()


def _batches(
    tensors: tuple[torch.Tensor, ...], per_step: int
) -> list[tuple[torch.Tensor, int | None]]:
    """One epoch's batches: rows shuffled (mlp); arm-episodes of like length together, the
    batches shuffled and each cut to its longest episode (gru: a third less padding to run
    the GRU over than random batches, whose longest is nearly always the longest of all)."""
    n = len(tensors[0])
    if len(tensors) == 2:
        perm = torch.randperm(n)
        return [(perm[i : i + per_step], None) for i in range(0, n, per_step)]
    lengths = tensors[2].sum(1)
    order = torch.argsort(lengths + torch.rand(n))  # ties broken at random
    chunks = [order[i : i + per_step] for i in range(0, n, per_step)]
    return [(chunks[j], int(lengths[chunks[j]].max())) for j in torch.randperm(len(chunks))]


def _fit_once(
    tensors: tuple[torch.Tensor, ...], cfg: SelectorConfig, seed: int, per_step: int
) -> nn.Module:
    torch.manual_seed(seed)
    net = net_for(cfg.memory, cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    for _ in range(cfg.fit_epochs()):
        for b, T in _batches(tensors, per_step):
            batch = [t[b] if T is None else t[b, :T] for t in tensors]
            mask = batch[2] if len(batch) >= 3 else None
            G = batch[3] if len(batch) == 4 else None
            loss = _loss(net, batch[0], batch[1], mask, G, cfg.cost_clip)
            opt.zero_grad()
            loss.backward()
            if cfg.memory == "gru":
                nn.utils.clip_grad_norm_(net.parameters(), GRAD_CLIP)
            opt.step()
    return net


def fit(data: list[tuple], cfg: SelectorConfig) -> tuple[nn.Module, Standardiser, list[float]]:
    """The net of cfg.memory minimising the mean expected relative cost, best of cfg.restarts
    seeds (cfg.seed, cfg.seed + 1, ...) by that cost on the training set. Returns the net,
    its input standardiser and every restart's cost."""
    threads = torch.get_num_threads()
    torch.set_num_threads(FIT_THREADS)
    try:
        return _fit(data, cfg)
    finally:
        torch.set_num_threads(threads)


def _fit(data: list[tuple], cfg: SelectorConfig) -> tuple[nn.Module, Standardiser, list[float]]:
    X, C = design(data, cfg.cost_clip)
    standardiser = Standardiser.of(X)
    if cfg.memory == "mlp":
        tensors: tuple[torch.Tensor, ...] = (torch.from_numpy(standardiser.apply(X.numpy())), C)
        per_step = cfg.batch
    else:
        tensors, per_step = padded(data, standardiser, cfg.cost_clip), cfg.sequence_batch
        if cfg.objective == "blend" and len(tensors) != 4:
            raise ValueError("objective 'blend' needs the members' error products (gram)")
    jobs = [(tensors, cfg, cfg.seed + r, per_step) for r in range(cfg.restarts)]
    if cfg.workers > 1 and len(jobs) > 1:
        # Restarts are independent: one process each, one torch thread each, so the file is
        # the one a single process would write (tested).
        with get_context("spawn").Pool(min(cfg.workers, len(jobs))) as pool:
            states = pool.map(_restart, jobs, chunksize=1)
    else:
        states = [_restart(job) for job in jobs]
    best, costs = None, []
    for state in states:
        net = net_for(cfg.memory, cfg.hidden)
        net.load_state_dict(state)
        costs.append(expected_cost(net, *tensors, clip=cfg.cost_clip))
        if costs[-1] == min(costs):
            best = net
    assert best is not None
    return best, standardiser, costs


def _restart(job: tuple) -> dict[str, torch.Tensor]:
    """One restart's fitted weights (a worker process's job)."""
    tensors, cfg, seed, per_step = job
    torch.set_num_threads(FIT_THREADS)
    return _fit_once(tensors, cfg, seed, per_step).state_dict()


__all__ = [
    "COST_CLIP",
    "DEFAULT_EPOCHS",
    "SELECTOR_REGIMES",
    "SelectorConfig",
    "arm_episodes",
    "design",
    "expected_cost",
    "fit",
    "padded",
    "relative_costs",
]
