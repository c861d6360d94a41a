"""Compiled per-agent MDP bookkeeping of the cell (cell_batch_mdp): observation layout.

A dozen numpy calls on (A, 39) arrays per step cost more than the arithmetic; one kernel
lays out every agent's observation row in the calibration_mdp order. IEEE arithmetic.
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}


@nb.njit(**JIT)
def observation_rows(
    step, x, mask, trust, prior_sigma, rms, ewma, ctx, step_clip, dev_clip, floor
):  # fmt: skip
    """obs (A, 3 P + 2 + C) float32 = [clip(step / trust), clip(x / prior), mask,
    log10 residual RMS, log10 EWMA, ctx (A, C)], masked slots 0, and the new EWMA (A,):
    lambda 0.2 over measured iterations (NaN RMS: nothing measured, EWMA kept; a missing
    feature reads 1 mm)."""
    A, P = x.shape
    C = ctx.shape[1]
    obs = np.empty((A, 3 * P + 2 + C), dtype=np.float32)
    new_ewma = np.empty(A)
    for r in range(A):
        measured, prev_ok = np.isfinite(rms[r]), np.isfinite(ewma[r])
        rms_feat = rms[r] if measured else (ewma[r] if prev_ok else 1.0)
        e = ewma[r]
        if measured:
            e = 0.2 * rms[r] + 0.8 * ewma[r] if prev_ok else rms[r]
        new_ewma[r] = e
        ewma_feat = e if np.isfinite(e) else 1.0
        for c in range(P):
            if mask[r, c]:
                s = min(max(step[r, c] / trust[r, c], -step_clip), step_clip)
                d = min(max(x[r, c] / prior_sigma[r, c], -dev_clip), dev_clip)
                obs[r, c], obs[r, P + c], obs[r, 2 * P + c] = s, d, 1.0
            else:
                obs[r, c], obs[r, P + c], obs[r, 2 * P + c] = 0.0, 0.0, 0.0
        obs[r, 3 * P] = np.log10(max(rms_feat, floor))
        obs[r, 3 * P + 1] = np.log10(max(ewma_feat, floor))
        for c in range(C):
            obs[r, 3 * P + 2 + c] = ctx[r, c]
    return obs, new_ewma


@nb.njit(**JIT)
def apply_actions(x, actions, mask, trust):
    """x + trust * clip(a, -1, 1) on the masked slots (A, P), and the mean excess of |a|
    beyond 1 over each row's masked slots (A,)."""
    A, P = x.shape
    out = np.empty((A, P))
    excess = np.empty(A)
    for r in range(A):
        over, n = 0.0, 0
        for c in range(P):
            a = actions[r, c]
            if mask[r, c]:
                over += max(abs(a) - 1.0, 0.0)
                n += 1
                out[r, c] = x[r, c] + trust[r, c] * min(max(a, -1.0), 1.0)
            else:
                out[r, c] = x[r, c] + 0.0
        excess[r] = over / max(n, 1)
    return out, excess


@nb.njit(**JIT)
def delivery(valid, collides, occluded, clearance):
    """Per arm of (A, N) pose flags: delivered mask (A, N), poses skipped for collision,
    lost to occlusion (not colliding), lost by the tracker (otherwise fine), min clearance."""
    A, N = valid.shape
    delivered = np.empty((A, N), dtype=np.bool_)
    counts = np.zeros((3, A), dtype=np.int64)
    c_min = np.empty(A)
    for r in range(A):
        m = np.inf
        for n in range(N):
            col, occ, ok = collides[r, n], occluded[r, n], valid[r, n]
            delivered[r, n] = ok and not col and not occ
            counts[0, r] += col
            counts[1, r] += occ and not col
            counts[2, r] += not ok and not col and not occ
            m = min(m, clearance[r, n])
        c_min[r] = m
    return delivered, counts[0], counts[1], counts[2], c_min


@nb.njit(**JIT)
def compact_readings(q, points, delivered):
    """Each arm's delivered readings moved to the front, zero-padded to the longest
    (cell_batch_mdp.pad_batches of one batch per arm, without building the batches first):
    q (A, M, 6), points (A, M, 3), weight (A, M) in {0, 1}, counts (A,); M >= 1."""
    A, N = delivered.shape
    counts = np.zeros(A, dtype=np.int64)
    for r in range(A):
        for n in range(N):
            counts[r] += delivered[r, n]
    M = max(counts.max() if A else 0, 1)
    qo = np.zeros((A, M, q.shape[2]))
    po = np.zeros((A, M, points.shape[2]))
    w = np.zeros((A, M))
    for r in range(A):
        i = 0
        for n in range(N):
            if delivered[r, n]:
                qo[r, i] = q[r, n]
                po[r, i] = points[r, n]
                w[r, i] = 1.0
                i += 1
    return qo, po, w, counts
