"""A supervised warm start for the steering actor: learn which fading memory pays, from paired
constant-forget rollouts, before PPO.

PPO on the steered filter has to find a gain of a few per cent in returns whose noise (the
regime a world drew, the exploration noise on five knobs, a 40-batch memory between a
decision and its effect) is far larger, and measured, it drifts away from its base instead
(checkpoints/README.md). The one knob that pays is the fading memory, and its value can be
measured directly: run the training worlds once per forget on a small grid, every run on the
same worlds and the same measurements (common random numbers), and record each arm's error
after every update. A sample is then one observation at (update t, arm r) with, per grid
forget, the mean error over updates t to t + `horizon` relative to the base forget's. The
actor's "forget now" output is fitted to minimise that cost, interpolated linearly in the
forget fraction: cost-sensitive regression, the classifier that a per-regime oracle is,
learnt from the features the deployed actor sees. Only the forget output is trained; the
other outputs stay exactly zero (their last-layer rows never receive a gradient), so every
other knob stays at the filter's default.

Two choices, measured on validation episodes (model card):
- A penalty on the squared action (`action_cost`). The per-sample costs are noisy, and without
  it the fit chased that noise, with forgets of 0.5 during tracker bursts: 1.04-1.05 of
  mhe_fading's E_T, against 0.985 with it.
- Every rollout's observations are samples, each with the same costs (`pool`). A policy that
  forgets more sees larger covariances and smaller innovations than the unsteered run does,
  and the pooled samples hold those states too.

The first-layer columns of the previous-action inputs are held at zero: in the constant
rollouts they are constant, so the fit cannot learn what they mean, and deployed they carry
the policy's own earlier outputs.
"""

from __future__ import annotations

import copy
import dataclasses
import multiprocessing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn

from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_mdp import ACTION_NAMES, OWN_NAMES, P_MAX, WINDOW_LOG2
from fleetcal.policies.steering_actor import linear_layers

FORGET_ACTION = ACTION_NAMES.index("forget")
WINDOW_ACTION = ACTION_NAMES.index("window")
FULL_WINDOW = round(2.0**WINDOW_LOG2)  # the steered filter's whole re-solve window
PREV_ACTION_FEATURES = tuple(
    3 * P_MAX + OWN_NAMES.index(n) for n in ("prev_q", "prev_gate", "prev_gain", "prev_forget")
)

Log = Callable[[str], None]


def checked_section(d: dict[str, Any] | None, cls: type, section: str) -> dict[str, Any]:
    """A copy of a config section with its keys and value types checked against the dataclass
    `cls` (its defaults' types) and its `forgets` (if given) sorted and checked: errors name
    `section` and the field."""
    if d is not None and not isinstance(d, dict):
        raise ValueError(f"{section}: expected a section of keys, got {d!r}")
    d = dict(d or {})
    known = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - set(known))
    if unknown:
        raise ValueError(f"{section}: unknown key(s) {unknown}; expected {sorted(known)}")
    for key, value in d.items():
        _check_type(f"{section}.{key}", value, known[key])
    if "forgets" in d:
        d["forgets"] = tuple(sorted(float(f) for f in d["forgets"]))
        if any(not 0.0 <= f < 1.0 for f in d["forgets"]) or len(d["forgets"]) < 2:
            raise ValueError(f"{section}.forgets: expected 2+ fractions in [0, 1)")
    return d


def _check_type(field: str, value: Any, annotation: str) -> None:
    """`value` of the field's declared kind (`bool`, `int`, `float`, `tuple[int | float, ...]`):
    YAML's "0.1" or true where a number belongs is a mistake, not a value to coerce."""
    integer = "int" in annotation

    def number(v: Any) -> bool:
        return isinstance(v, int if integer else int | float) and not isinstance(v, bool)

    if annotation == "bool":
        ok, what = isinstance(value, bool), "true or false"
    elif annotation.startswith("tuple"):
        ok = isinstance(value, list | tuple) and all(number(v) for v in value)
        what = f"a list of {'integers' if integer else 'numbers'}"
    elif annotation in ("int", "float"):
        ok, what = number(value), "an integer" if integer else "a number"
    else:
        return
    if not ok:
        raise ValueError(f"{field}: expected {what}, got {value!r}")


@dataclass(frozen=True)
class ImitationConfig:
    """`training.imitation` of a train config (all optional)."""

    forgets: tuple[float, ...] = (0.0, 0.07, 0.15, 0.25)
    steps: int = 1500  # env steps of every constant-forget rollout
    horizon: int = 20  # updates ahead a sample's cost averages over
    epochs: int = 60
    batch: int = 1024
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    holdout: float = 0.2  # fraction of episodes held out to pick the epoch
    workers: int = 1  # processes for the rollouts (one rollout per grid forget)
    action_cost: float = 0.0  # weight of the mean squared forget action (departures from base)
    pool: bool = True  # samples from every rollout's observations, not the base's alone
    windows: tuple[int, ...] = ()  # re-solve windows (batches) to fit too; () = forget only

    @staticmethod
    def from_dict(d: dict[str, Any] | None) -> ImitationConfig:
        d = checked_section(d, ImitationConfig, "training.imitation")
        for k in ("steps", "horizon", "epochs", "batch", "workers"):
            if k in d and d[k] < 1:
                raise ValueError(f"training.imitation.{k}: expected an integer >= 1, got {d[k]}")
        for k in ("learning_rate", "holdout"):
            if k in d and not 0 < d[k] < (1 if k == "holdout" else float("inf")):
                what = "in (0, 1)" if k == "holdout" else "> 0"
                raise ValueError(f"training.imitation.{k}: expected a number {what}, got {d[k]}")
        if d.get("windows"):
            d["windows"] = tuple(sorted({int(w) for w in d["windows"]}, reverse=True))
            w = d["windows"]
            if w[0] != FULL_WINDOW or w[-1] < 1 or len(w) < 2:
                raise ValueError(
                    f"training.imitation.windows: expected 2+ batch counts from {FULL_WINDOW} "
                    "(the whole window) down to 1"
                )
        else:
            d["windows"] = ()
        return ImitationConfig(**d)


def forget_of(a: torch.Tensor, base: float) -> torch.Tensor:
    """The forget fraction an action's "forget now" value a gives around a base fading
    (steered_mdp.steering with SteeredEKF._forget): b (1 - d) + (1 - b) u."""
    a = a.clamp(-1.0, 1.0)
    return base * (1.0 - (-a).clamp(min=0.0)) + (1.0 - base) * a.clamp(min=0.0) ** 2


def action_for(forget: float, base: float) -> float:
    """The "forget now" value whose forget fraction is `forget` (the inverse of forget_of)."""
    if forget < base:
        return -(1.0 - forget / base)
    return float(np.sqrt((forget - base) / (1.0 - base)))


def window_halvings(a: torch.Tensor) -> torch.Tensor:
    """How many halvings of the whole re-solve window a window action a gives
    (steered_mdp.steering): log2(40 / window) = -WINDOW_LOG2 min(a, 0), 0 at a >= 0."""
    return -WINDOW_LOG2 * a.clamp(-1.0, 0.0)


def window_action(window: int) -> float:
    """The window action that re-solves `window` of the FULL_WINDOW batches."""
    return -float(np.log2(FULL_WINDOW / window)) / WINDOW_LOG2


@dataclass
class ForgetData:
    """Samples of the constant-forget rollouts: obs (N, D), episode ids (N,), costs (N, K)
    relative to the base forget's, on the grid `forgets` (K,)."""

    obs: np.ndarray
    episode: np.ndarray
    cost: np.ndarray
    forgets: np.ndarray
    windows: np.ndarray | None = None  # with a window grid: cost (N, K * W), forget-major

    def labels(self) -> list[str]:
        if self.windows is None:
            return [f"forget_{f:g}" for f in self.forgets]
        return [f"forget_{f:g}_window_{w}" for f in self.forgets for w in self.windows]

    def summary(self) -> dict[str, float]:
        """Mean relative cost of each constant forget and of the per-sample best (the oracle)."""
        mean = self.cost.mean(0)
        out = {k: float(c) for k, c in zip(self.labels(), mean, strict=True)}
        out["oracle"] = float(self.cost.min(1).mean())
        return out


def rollout_errors(
    cells: SteeredCells, action: np.ndarray, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Drive every row with one constant action: observations (T, R, D) before each update,
    errors after it (T, R), done flags (T, R) and episode numbers (T, R)."""
    R = cells.R
    act = np.tile(action, (R, 1))
    obs = np.zeros((steps, R, cells.obs.shape[1]), np.float32)
    err, done = np.zeros((steps, R)), np.zeros((steps, R), bool)
    episode = np.zeros((steps, R), np.int64)
    for t in range(steps):
        obs[t] = cells.obs
        for c, s in enumerate(cells.slots):
            episode[t, cells.rows[c]] = s.episode
        _, _, done[t], _ = cells.step(act)
        err[t] = cells.last_e_new
    return obs, err, done, episode


def windowed_costs(
    err: np.ndarray, done: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Mean error over the next `horizon` updates of each (t, r) sample, within its episode
    (K, T, R), and which samples lie in an episode that finished (T, R)."""
    K, T, R = err.shape
    out = np.full((K, T, R), np.nan)
    complete = np.zeros((T, R), bool)
    for r in range(R):
        ends = np.flatnonzero(done[:, r])
        start = 0
        for end in ends:
            seg = err[:, start : end + 1, r]
            csum = np.concatenate([np.zeros((K, 1)), np.cumsum(seg, axis=1)], axis=1)
            n = seg.shape[1]
            i = np.arange(n)
            j = np.minimum(i + horizon, n)
            out[:, start : end + 1, r] = (csum[:, j] - csum[:, i]) / (j - i)
            complete[start : end + 1, r] = True
            start = end + 1
    return out, complete


def collect(
    make_cells: Callable[[], SteeredCells],
    cfg: ImitationConfig,
    base: float,
    action_dim: int,
) -> ForgetData:
    """Paired constant-forget rollouts of the same worlds (one SteeredCells per grid forget,
    each from `make_cells`, a picklable callable that must draw the same worlds every call),
    as ForgetData."""
    grid = sorted(set(cfg.forgets) | {base})
    windows = list(cfg.windows) or [FULL_WINDOW]
    jobs = []
    for f in grid:
        for w in windows:
            a = np.zeros(action_dim)
            a[FORGET_ACTION] = action_for(f, base)
            if cfg.windows:
                a[WINDOW_ACTION] = window_action(w)
            jobs.append((make_cells, a, cfg.steps))
    results = run_jobs(jobs, cfg.workers)
    k_base = grid.index(base) * len(windows)  # the base forget with the whole window
    _, _, done, episode = results[k_base]
    for k, (_, _, d, ep) in enumerate(results):
        if not (np.array_equal(d, done) and np.array_equal(ep, episode)):
            raise RuntimeError(f"rollout {k}: the rollouts drew different worlds")
    err = np.stack([res[1] for res in results])
    cost, complete = windowed_costs(err, done, cfg.horizon)
    rel = cost / np.maximum(cost[k_base], 1e-9)
    keep = complete & np.all(np.isfinite(rel), axis=0)
    if not keep.any():
        raise ValueError(
            f"training.imitation.steps: {cfg.steps} steps finished no episode; expected at "
            "least the regimes' longest horizon"
        )
    sources = results if cfg.pool else [results[k_base]]
    cost_rows = np.moveaxis(rel, 0, -1)[keep]
    return ForgetData(
        obs=np.concatenate([res[0][keep] for res in sources]),
        episode=np.tile(episode[keep], len(sources)),
        cost=np.tile(cost_rows, (len(sources), 1)),
        forgets=np.array(grid),
        windows=np.array(windows) if cfg.windows else None,
    )


def _rollout_job(job: tuple[Callable[[], SteeredCells], np.ndarray, int]) -> tuple:
    make_cells, action, steps = job
    return rollout_errors(make_cells(), action, steps)


def run_jobs(jobs: Sequence[tuple], workers: int = 1) -> list:
    """The rollouts, in `workers` forked processes (serially for 1)."""
    if workers <= 1:
        return [_rollout_job(j) for j in jobs]
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(min(workers, len(jobs))) as pool:
        return pool.map(_rollout_job, jobs, chunksize=1)


def interpolated_cost(forget: torch.Tensor, grid: torch.Tensor, cost: torch.Tensor) -> torch.Tensor:
    """Each sample's cost (N, K) on the grid (K,), linear in the forget between grid points and
    flat beyond the ends (N,)."""
    f = forget.clamp(float(grid[0]), float(grid[-1]))
    i = torch.searchsorted(grid, f.detach(), right=True).clamp(1, len(grid) - 1)
    lo, hi = grid[i - 1], grid[i]
    t = (f - lo) / (hi - lo)
    c_lo = cost.gather(1, (i - 1)[:, None])[:, 0]
    c_hi = cost.gather(1, i[:, None])[:, 0]
    return c_lo + t * (c_hi - c_lo)


def _bracket(v: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Upper grid index (1..K-1) and the fraction of the way from the lower one."""
    v = v.clamp(float(grid[0]), float(grid[-1]))
    i = torch.searchsorted(grid, v.detach(), right=True).clamp(1, len(grid) - 1)
    return i, (v - grid[i - 1]) / (grid[i] - grid[i - 1])


def bilinear_cost(
    forget: torch.Tensor,
    halvings: torch.Tensor,
    fgrid: torch.Tensor,
    hgrid: torch.Tensor,
    cost: torch.Tensor,
) -> torch.Tensor:
    """Each sample's cost (N, K * W) on the forget (K,) x window-halvings (W,) grid,
    bilinear inside it and flat beyond its edges (N,)."""
    i, tf = _bracket(forget, fgrid)
    j, th = _bracket(halvings, hgrid)
    W, n = len(hgrid), torch.arange(len(cost))
    c = lambda a, b: cost[n, a * W + b]  # noqa: E731
    return (
        (1 - tf) * (1 - th) * c(i - 1, j - 1)
        + tf * (1 - th) * c(i, j - 1)
        + (1 - tf) * th * c(i - 1, j)
        + tf * th * c(i, j)
    )


def fit_actor(
    actor: nn.Module, data: ForgetData, cfg: ImitationConfig, base: float, seed: int, log: Log
) -> dict[str, float]:
    """Fit the actor's forget output to the data (module docstring), in place; keeps the epoch
    with the lowest held-out cost. Returns the held-out costs of the fit, of the base, of the
    best constant forget and of the per-sample oracle."""
    gen = torch.Generator().manual_seed(seed)
    episodes = np.unique(data.episode)
    rng = np.random.default_rng(seed)
    held = rng.choice(episodes, max(1, round(cfg.holdout * len(episodes))), replace=False)
    is_held = np.isin(data.episode, held)
    X = torch.from_numpy(data.obs.astype(np.float32))
    C = torch.from_numpy(data.cost.astype(np.float32))
    grid = torch.from_numpy(data.forgets.astype(np.float32))
    tr, ho = torch.from_numpy(~is_held), torch.from_numpy(is_held)
    first = linear_layers(actor.mlp)[0]
    blind = torch.tensor(PREV_ACTION_FEATURES)
    with torch.no_grad():
        first.weight[:, blind] = 0.0
    opt = torch.optim.Adam(
        actor.mlp.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay
    )

    hgrid = None
    if data.windows is not None:
        hgrid = torch.from_numpy(np.log2(FULL_WINDOW / data.windows).astype(np.float32))

    def cost_of(idx: torch.Tensor, penalised: bool = False) -> torch.Tensor:
        out = actor(TensorDict({"policy": X[idx]}, batch_size=[len(idx)]))
        a = out[:, FORGET_ACTION]
        if hgrid is None:
            cost = interpolated_cost(forget_of(a, base), grid, C[idx])
            return cost + cfg.action_cost * a**2 if penalised else cost
        aw = out[:, WINDOW_ACTION]
        cost = bilinear_cost(forget_of(a, base), window_halvings(aw), grid, hgrid, C[idx])
        return cost + cfg.action_cost * (a**2 + aw**2) if penalised else cost

    ho_idx, tr_idx = torch.nonzero(ho)[:, 0], torch.nonzero(tr)[:, 0]
    with torch.no_grad():
        best = float(cost_of(ho_idx).mean())
    start = best
    best_state, best_epoch = copy.deepcopy(actor.state_dict()), 0
    actor.train()
    for epoch in range(1, cfg.epochs + 1):
        perm = tr_idx[torch.randperm(len(tr_idx), generator=gen)]
        for b in range(0, len(perm), cfg.batch):
            loss = cost_of(perm[b : b + cfg.batch], penalised=True).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            with torch.no_grad():
                first.weight[:, blind] = 0.0
        with torch.no_grad():
            held_cost = float(cost_of(ho_idx).mean())
        if held_cost < best:
            best, best_state, best_epoch = held_cost, copy.deepcopy(actor.state_dict()), epoch
    actor.load_state_dict(best_state)
    Ch = data.cost[is_held]
    stats = {
        "held_out_cost": best,
        "held_out_cost_at_zero_action": start,
        "held_out_best_constant": float(Ch.mean(0).min()),
        "held_out_oracle": float(Ch.min(1).mean()),
        "epoch": float(best_epoch),
        "samples": float(len(X)),
        "episodes": float(len(episodes)),
    }
    log(
        "imitation: held-out cost {held_out_cost:.4f} of the base (zero action "
        "{held_out_cost_at_zero_action:.4f}, best constant {held_out_best_constant:.4f}, "
        "per-sample oracle {held_out_oracle:.4f}), epoch {epoch:.0f}, {samples:.0f} samples of "
        "{episodes:.0f} episodes".format(**stats)
    )
    return stats
