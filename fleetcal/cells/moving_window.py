"""The recent batches of B filters, kept so that a filter can re-solve them relinearised.

A one-pass EKF linearises each batch once, at the estimate of its day; early batches, met
millimetres from the truth, stay baked in with the wrong Jacobian. lm_elastic re-solves its
whole history at every update and ends 20-30 % below the filter on the same model. The window
keeps the last batches of each arm (joints, points, torques) with the prior the filter
had before each, so a re-solve of the last L batches is a moving-horizon estimate: the
prior before the window is the arrival cost, the window's data are fitted at the current state.

A "forget now" of fraction beta at some batch says the state may have jumped there: every
earlier batch keeps (1 - beta) of its information (compounded over later forgets), and the
arrival cost moves the same fraction of the way back to the filter's initial prior. Without
this the re-solve would hold the window's pre-jump data as if nothing had happened, and undo
the filter's own covariance reset.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass
class _Batch:
    q: np.ndarray  # (B, M, 6)
    points: np.ndarray  # (B, M, 3)
    weight: np.ndarray  # (B, M), 0 for padding (the re-solve weighs the rest itself)
    tau: np.ndarray | None  # (B, M, 6) nominal torques (elastic states), or None
    x_prior: np.ndarray  # (B, n) the filter's state before this batch
    P_prior: np.ndarray  # (B, n, n) its covariance, inflated for this step
    inflation: np.ndarray  # (B,) process-noise multiples (q_scale * dt / period) of this step
    forget: np.ndarray  # (B,) "forget now" fraction applied before this batch


class MovingWindow:
    """Up to `capacity` batches of B rows; `count` (B,) says how many belong to each row's
    current episode."""

    def __init__(self, rows: int, capacity: int) -> None:
        self.capacity = int(capacity)
        self.batches: deque[_Batch] = deque(maxlen=max(self.capacity, 1))
        self.count = np.zeros(rows, int)
        # The window's q, points, weight and tau concatenated along the points axis, kept up
        # to date at every push (one copy instead of re-joining every batch at every re-solve).
        self._joined: list[np.ndarray | None] | None = None

    def push(
        self,
        q: np.ndarray,
        points: np.ndarray,
        weight: np.ndarray,
        tau: np.ndarray | None,
        x_prior: np.ndarray,
        P_prior: np.ndarray,
        inflation: np.ndarray,
        forget: np.ndarray | None = None,
    ) -> None:
        beta = np.zeros(len(self.count)) if forget is None else np.asarray(forget, float)
        full = len(self.batches) == self.batches.maxlen
        dropped = self.batches[0].weight.shape[1] if full else 0
        self.batches.append(
            _Batch(q, points, weight, tau, x_prior.copy(), P_prior.copy(), inflation.copy(), beta)
        )
        self.count = np.minimum(self.count + 1, self.capacity)
        if self._joined is not None:
            per_point = [
                None if old is None else np.concatenate([old[:, dropped:], new], axis=1)
                for old, new in zip(self._joined[:4], (q, points, weight, tau), strict=True)
            ]
            per_batch = [
                np.concatenate([old[int(full) :], new[None]])
                for old, new in zip(
                    self._joined[4:], self._per_batch(self.batches[-1]), strict=True
                )
            ]
            self._joined = per_point + per_batch

    @staticmethod
    def _per_batch(b: _Batch) -> tuple[np.ndarray, np.ndarray]:
        return b.inflation, 1.0 - b.forget

    def _joined_arrays(self) -> list[np.ndarray | None]:
        """q, points, weight, tau (B, sum M, ...) and inflation, 1 - forget (batches, B)."""
        if self._joined is None:
            window = list(self.batches)
            tau = None if window[0].tau is None else np.concatenate([b.tau for b in window], 1)
            self._joined = [
                np.concatenate([b.q for b in window], axis=1),
                np.concatenate([b.points for b in window], axis=1),
                np.concatenate([b.weight for b in window], axis=1),
                tau,
                np.stack([b.inflation for b in window]),
                np.stack([1.0 - b.forget for b in window]),
            ]
        return self._joined

    def problem(self, L: np.ndarray, Q: np.ndarray, P0: np.ndarray) -> tuple[np.ndarray, ...]:
        """Each row's last L[b] batches, concatenated (B, sum M, ...) with zero weight beyond
        L[b], each batch's information fraction fade (B, sum M) after later forgets, and the
        arrival cost: the prior before its first batch, inflated by the process noise
        Q (B, n, n) of the later steps (the state is held constant inside the window) and
        moved back towards the initial prior P0 (B, n, n) by the forgets after it."""
        Lmax = int(L.max())
        window = list(self.batches)[-Lmax:]
        age = np.arange(Lmax)[::-1]  # 0 = newest
        sizes = [b.weight.shape[1] for b in window]  # points per batch (padding included)
        start = -sum(sizes)
        joined = self._joined_arrays()
        q, pts, weight, tau = (None if a is None else a[:, start:] for a in joined[:4])
        inside = np.repeat((age[None, :] < L[:, None]).astype(float), sizes, axis=1)
        w = weight * inside
        rows = np.arange(len(L))
        first = np.where(L > 0, Lmax - L, Lmax - 1)
        x_a = np.stack([window[f].x_prior[r] for r, f in zip(rows, first, strict=True)])
        P_a = np.stack([window[f].P_prior[r] for r, f in zip(rows, first, strict=True)])
        infl = joined[4][-Lmax:]  # (Lmax, B)
        later = np.arange(Lmax)[:, None] > first[None, :]
        P_a = P_a + Q * (infl * later).sum(axis=0)[:, None, None]
        keep = joined[5][-Lmax:]  # (Lmax, B)
        # Information left to batch i: the product of (1 - beta) over the batches after it.
        after = np.concatenate([np.cumprod(keep[::-1], axis=0)[::-1][1:], np.ones_like(keep[:1])])
        fade = np.repeat(after.T, sizes, axis=1)
        kept = np.where(later, keep, 1.0).prod(axis=0)  # forgets after the first batch
        P_a = P_a + (1.0 - kept)[:, None, None] * (P0 - P_a)
        return q, pts, w, fade, tau, x_a, P_a

    def adopt(self, old: MovingWindow, keep: np.ndarray) -> None:
        """Rows `keep` take the old window's batches (same rows, same capacity); the others
        start empty."""
        self.batches = deque(old.batches, maxlen=old.batches.maxlen)
        self._joined = None
        self.count = np.zeros_like(old.count)
        self.count[keep] = old.count[keep]
