"""One step of policy iteration on the fading memory: measure what each "forget now" costs
from the states a policy actually visits, then fit the actor to the cheapest.

The constant-forget rollouts of forget_imitation price a forget held for a whole episode, so
they cannot price the one decision that matters after a step fault: forget much, once, then
go back to the usual memory. Here a continuation policy pi drives the training worlds; every
`every` updates the whole process is forked once per grid forget (a perfect snapshot: worlds,
filters, random streams), each child applies its forget to every arm for one update and then
follows pi for `horizon` - 1 more, within each arm's episode. A sample is the observation at
the branch with, per grid forget, the mean error over those updates relative to the base
forget's: Q^pi(s, a) on the grid, with common random numbers. The fit (forget_imitation.
fit_actor) then gives the greedy policy of that Q, which the policy improvement theorem says is
no worse than pi where the fit is exact. Measured from the shipped fit, it was not: the refit
repeated the big forgets that a one-update branch never priced (1.05x the fit on validation),
and with `hold` it came within 0.4 % of the fit without beating it (model card).
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.policies.forget_imitation import (
    FORGET_ACTION,
    ForgetData,
    action_for,
    checked_section,
)

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class BranchConfig:
    """`training.branching` of a train config (all optional)."""

    forgets: tuple[float, ...] = (0.0, 0.07, 0.15, 0.35, 0.8)
    steps: int = 600  # updates of the continuation rollout
    every: int = 3  # updates between branch points
    horizon: int = 10  # updates a branch's cost averages over (within the episode)
    workers: int = 2  # branches run at once
    action_cost: float = 0.005  # the refit's penalty on the squared forget action
    hold: bool = False  # keep the branch's forget for the whole horizon, not the first update

    @staticmethod
    def from_dict(d: dict[str, Any] | None) -> BranchConfig:
        d = checked_section(d, BranchConfig, "training.branching")
        for k in ("steps", "every", "horizon", "workers"):
            if k in d and int(d[k]) < 1:
                raise ValueError(f"training.branching.{k}: expected an integer >= 1")
        return BranchConfig(**d)


def branch_errors(
    cells: SteeredCells, policy: Policy, first: np.ndarray, horizon: int, hold: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Apply `first` (R, A) once (or its forget at every update, `hold`), then `policy`:
    errors after each update (H, R) and done flags (H, R). Runs in a forked child: it
    consumes the snapshot it was given."""
    err, done = np.zeros((horizon, cells.R)), np.zeros((horizon, cells.R), bool)
    act = first
    for h in range(horizon):
        _, _, done[h], _ = cells.step(act)
        err[h] = cells.last_e_new
        if h + 1 < horizon:
            act = np.array(policy(cells.obs), float, copy=True)
            if hold:
                act[:, FORGET_ACTION] = first[:, FORGET_ACTION]
    return err, done


def episode_mean(err: np.ndarray, done: np.ndarray) -> np.ndarray:
    """Mean error per row (H, R) -> (R,) up to and including the row's first episode end."""
    ended = np.cumsum(done, axis=0) - done  # ends strictly before update h
    keep = ended == 0
    return (err * keep).sum(0) / np.maximum(keep.sum(0), 1)


def _child(
    conn: Any, cells: SteeredCells, policy: Policy, first: np.ndarray, H: int, hold: bool
) -> None:
    conn.send(branch_errors(cells, policy, first, H, hold))
    conn.close()


def branch_costs(
    cells: SteeredCells,
    policy: Policy,
    actions: list[np.ndarray],
    horizon: int,
    workers: int,
    hold: bool = False,
) -> np.ndarray:
    """Each first action's cost (K, R), every branch a fork of the current process."""
    ctx = multiprocessing.get_context("fork")
    out: list[np.ndarray | None] = [None] * len(actions)
    for lo in range(0, len(actions), workers):
        running = []
        for k in range(lo, min(lo + workers, len(actions))):
            recv, send = ctx.Pipe(duplex=False)
            p = ctx.Process(target=_child, args=(send, cells, policy, actions[k], horizon, hold))
            p.start()
            send.close()
            running.append((k, p, recv))
        for k, p, recv in running:
            try:
                err, done = recv.recv()
            except EOFError:
                err = done = None  # the child died before it reported
            p.join()
            if p.exitcode != 0 or err is None:
                raise RuntimeError(f"branch {k} exited with {p.exitcode} before it reported")
            out[k] = episode_mean(err, done)
    return np.stack(out)


def collect_branched(
    cells: SteeredCells,
    policy: Policy,
    cfg: BranchConfig,
    base: float,
    log: Callable[[str], None] = lambda s: None,
) -> ForgetData:
    """Q^policy on the forget grid at every `every`-th update of the policy's own rollout."""
    grid = sorted(set(cfg.forgets) | {base})
    k_base = grid.index(base)
    obs, cost, episode = [], [], []
    for t in range(cfg.steps):
        if t % cfg.every == 0:
            a_pi = policy(cells.obs)
            firsts = []
            for f in grid:
                a = np.array(a_pi, float, copy=True)
                a[:, FORGET_ACTION] = action_for(f, base)
                firsts.append(a)
            c = branch_costs(cells, policy, firsts, cfg.horizon, cfg.workers, cfg.hold)
            obs.append(cells.obs.copy())
            cost.append((c / np.maximum(c[k_base], 1e-9)).T)
            ep = np.zeros(cells.R, np.int64)
            for ci, s in enumerate(cells.slots):
                ep[cells.rows[ci]] = s.episode
            episode.append(ep)
            if len(obs) % 20 == 0:
                log(f"branching: {len(obs)} branch points, update {t} of {cfg.steps}")
        cells.step(policy(cells.obs))
    return ForgetData(
        obs=np.concatenate(obs).astype(np.float32),
        episode=np.concatenate(episode),
        cost=np.concatenate(cost),
        forgets=np.array(grid),
    )
