"""Compiled per-agent MDP bookkeeping of the cell (cell_batch_mdp): observation layout, actions,
delivery and a step's scores.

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
def observation_rows_of_columns(
    step, sq, n, x, mask, trust, prior_sigma, ewma, lost, temperature_change, payload,
    clearance, time_fraction, step_clip, dev_clip, floor,
):  # fmt: skip
    """observation_rows from the Gauss-Newton kernel's sums and a ContextColumns' columns, as
    cell_batch_mdp.residual_features and observations (from context objects) compute them:
    obs, the new EWMA and the residual RMS (A,) in mm (NaN where nothing was measured)."""
    A = x.shape[0]
    rms = np.empty(A)
    ctx = np.empty((A, 5))
    for r in range(A):
        rms[r] = np.sqrt(sq[r] / n[r]) * 1e3 if n[r] > 0 else np.nan
        c = clearance[r]
        ctx[r, 0] = lost[r]
        ctx[r, 1] = temperature_change[r] / 10.0
        ctx[r, 2] = payload[r]
        ctx[r, 3] = time_fraction
        ctx[r, 4] = c if (c < 2.0 or c != c) else 2.0  # np.minimum(c, 2.0)
    obs, new_ewma = observation_rows(
        step, x, mask, trust, prior_sigma, rms, ewma, ctx, step_clip, dev_clip, floor
    )
    return obs, new_ewma, rms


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


@nb.njit(**JIT)
def _block_sum(v, start, n):
    """numpy's pairwise summation below its block size (n <= 128): eight partial sums."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += v[start + i]
        return res
    r0, r1, r2, r3 = v[start], v[start + 1], v[start + 2], v[start + 3]
    r4, r5, r6, r7 = v[start + 4], v[start + 5], v[start + 6], v[start + 7]
    end = n - n % 8
    i = 8
    while i < end:
        j = start + i
        r0, r1, r2, r3 = r0 + v[j], r1 + v[j + 1], r2 + v[j + 2], r3 + v[j + 3]
        r4, r5, r6, r7 = r4 + v[j + 4], r5 + v[j + 5], r6 + v[j + 6], r7 + v[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += v[start + i]
        i += 1
    return res


@nb.njit(**JIT)
def pairwise_sum(v, start, n):
    """Sum of v[start:start + n] in numpy's own order (blocks of up to 128, halves above, the
    halves rounded down to a multiple of 8), so a kernel's sums equal numpy's bit for bit
    (tests/cells/test_step_scores.py). The halving runs on an explicit stack: numba's cache
    does not keep a recursive function (one loaded from it crashes)."""
    if n <= 128:
        return _block_sum(v, start, n)
    f_start = np.empty(64, dtype=np.int64)
    f_n = np.empty(64, dtype=np.int64)
    f_phase = np.zeros(64, dtype=np.int64)
    f_left = np.empty(64)
    top, ret = 0, 0.0
    f_start[0], f_n[0] = start, n
    while top >= 0:
        s, m = f_start[top], f_n[top]
        if m <= 128:
            ret = _block_sum(v, s, m)
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if f_phase[top] == 0:  # the left half first
            f_phase[top] = 1
            top += 1
            f_start[top], f_n[top], f_phase[top] = s, half, 0
        elif f_phase[top] == 1:  # the left half's sum is in ret: the right half next
            f_left[top], f_phase[top] = ret, 2
            top += 1
            f_start[top], f_n[top], f_phase[top] = s + half, m - half, 0
        else:
            ret = f_left[top] + ret
            top -= 1
    return ret


@nb.njit(**JIT)
def e_rms_rows(predicted, truth):
    """cell_batch_mdp.e_rms_mm in numpy's order: RMS over V of |truth - predicted|, mm (A,)."""
    A, V = predicted.shape[0], predicted.shape[1]
    out = np.empty(A)
    sq = np.empty(V)
    for a in range(A):
        for v in range(V):
            s = -0.0
            for c in range(3):
                d = truth[a, v, c] - predicted[a, v, c]
                s += d * d
            sq[v] = s
        out[a] = np.sqrt(pairwise_sum(sq, 0, V) / V) * 1e3
    return out


@nb.njit(**JIT)
def _at_least(e, floor):
    """np.maximum(e, floor) for a finite floor: NaN stays NaN."""
    return e if (e > floor or e != e) else floor


@nb.njit(**JIT)
def step_scores(
    predicted, truth, next_truth, e_prev, e_initial, actions, mask, excess, skipped, n_meas,
    kind, action_cost, trust_penalty, collision_penalty, last, horizon, floor,
):  # fmt: skip
    """One env step's scores per agent, as cell_batch_mdp.e_rms_mm and rewards compute them:
    e_new (A,) against truth, e_next (A,) against next_truth, the gain's argument (A,) and
    the cost (A,). kind 0 (multi_objective) and 1 (sparse, on the last step) give the ratio
    whose log is the gain, kind 1 before the last step 0, kind 2 (time_weighted) the gain;
    the log stays numpy's (its own vectorised log, whose last bits a kernel's need not share)."""
    A, P = actions.shape
    e_new = e_rms_rows(predicted, truth)
    e_next = e_rms_rows(predicted, next_truth)
    gain = np.empty(A)
    cost = np.empty(A)
    sq = np.empty(P)
    for r in range(A):
        for c in range(P):
            a = actions[r, c] if mask[r, c] else 0.0
            sq[c] = a * a
        cost[r] = (
            action_cost * (pairwise_sum(sq, 0, P) / P)
            + trust_penalty * excess[r]
            + collision_penalty * (skipped[r] / n_meas)
        )
        if kind == 0:
            gain[r] = _at_least(e_prev[r], floor) / _at_least(e_new[r], floor)
        elif kind == 1:
            gain[r] = _at_least(e_initial[r], floor) / _at_least(e_new[r], floor) if last else 0.0
        else:
            gain[r] = -(e_new[r] / _at_least(e_initial[r], floor)) / horizon
    return e_new, e_next, gain, cost


@nb.njit(**JIT)
def all_finite(a):
    """Whether every element of a (A, P) is finite (no NaN, no inf): the actions' check."""
    finite = True
    for r in range(a.shape[0]):
        for c in range(a.shape[1]):
            finite = finite and np.isfinite(a[r, c])
    return finite


@nb.njit(**JIT)
def context_rows(delivered, n, payload, rated, clearance, cap):
    """ContextColumns' arrays (A,) as context_columns' numpy computes them: the lost fraction
    1 - min(delivered, n) / n, the payload over the rated one, the clearance under the cap
    (np.fmin: inf and NaN give the cap)."""
    A = delivered.shape[0]
    lost, fraction, capped = np.empty(A), np.empty(A), np.empty(A)
    for r in range(A):
        lost[r] = 1.0 - min(delivered[r], n) / n
        fraction[r] = payload[r] / rated[r]
        c = clearance[r]
        capped[r] = cap if c != c else min(c, cap)
    return lost, fraction, capped
