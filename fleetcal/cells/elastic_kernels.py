"""Compiled kernels of the elastic filter's re-solve: the elastic Jacobian columns and the
scaled and weighted Jacobian pair of the normal equations.

Why compiled: as numpy each is a few passes over (B, M, 3, 51) arrays with a fancy index, a
concatenation and temporaries, together about a third of a 40-batch re-solve. The arithmetic
is exactly that of the numpy expressions they replaced (the concatenated elastic columns, and
SteeredEKF._resolve's J * scale and Js * weight): the same products in the same order, IEEE
(no fastmath), so the bits did not change (checked on recorded episodes of every filter row).
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
N_ELASTIC_JOINTS = 6


@nb.njit(**JIT)
def with_elastic_columns(J, tau, sign, theta_slots, live):
    """[J, d point / d c, d point / d b] (B, M, 3, P + 12) from the geometric Jacobian J
    (B, M, 3, P) at the deflected angles, torques tau (B, M, 6), joint signs (B, 6) and the
    joint-offset slots (6,): d/dc_j = -sign_j dp/dtheta_j tau_j, d/db_j = ... sign(tau_j).
    Points where live (B, M) is unset read zero (padding, whose J is zero already)."""
    B, M, _, P = J.shape
    out = np.empty((B, M, 3, P + 2 * N_ELASTIC_JOINTS))  # (np.zeros: fresh pages, slower)
    for b in range(B):
        for m in range(M):
            if not live[b, m]:
                out[b, m] = 0.0
                continue
            for i in range(3):
                for k in range(P):
                    out[b, m, i, k] = J[b, m, i, k]
                for j in range(N_ELASTIC_JOINTS):
                    neg = -(J[b, m, i, theta_slots[j]] * sign[b, j])
                    t = tau[b, m, j]
                    s = 1.0 if t > 0.0 else (-1.0 if t < 0.0 else (0.0 if t == 0.0 else t))
                    out[b, m, i, P + j] = neg * t
                    out[b, m, i, P + N_ELASTIC_JOINTS + j] = neg * s
    return out


@nb.njit(**JIT)
def scaled_and_weighted(J, scale, weight):
    """Js = J * scale (per column, (B, n)) and Jw = Js * weight (per point, (B, M)), both
    (B, M, 3, n): the two sides of the re-solve's weighted normal equations."""
    B, M, R, n = J.shape
    Js = np.empty_like(J)
    Jw = np.empty_like(J)
    for b in range(B):
        for m in range(M):
            w = weight[b, m]
            if w == 0.0:  # the row is zero in Jw, so its Js row only ever meets zeros
                Js[b, m] = 0.0
                Jw[b, m] = 0.0
                continue
            for i in range(R):
                for k in range(n):
                    v = J[b, m, i, k] * scale[b, k]
                    Js[b, m, i, k] = v
                    Jw[b, m, i, k] = v * w
    return Js, Jw
