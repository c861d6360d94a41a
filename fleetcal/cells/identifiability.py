"""Which parameters a pose set can identify: QR with column pivoting on the scaled Jacobian.

Same idea as FIGAROH's base-parameter selection: scale each column to a typical magnitude,
pivot, and keep the columns whose R diagonal stays above a relative tolerance. With a
position-only tracker and an off-axis tool point a 6R arm yields 4R + 2P + 3 = 27.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from fleetcal.cells import arm_list_memo, kin_kernels, kinematics, params, pose_kernels
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import N_PARAMS, candidate_mask, typical_scale

RANK_TOL = 1e-6
TIE_TOL = 1e-9  # relative: rounding noise is ~1e-15, genuine differences far larger


def stacked_jacobian(geom: ArmGeometry, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(3N, 39) Jacobian of one arm over N poses (kinematics.identification_jacobian's,
    from the compiled kernel)."""
    table = tuple(v[None] for v in pose_kernels.arm_table(geom))
    x = np.ascontiguousarray(x, dtype=float)[None]
    q1 = np.ascontiguousarray(q, dtype=float)[None]
    J, _ = kin_kernels.jacobian(*table, x, q1, 0, np.ones(q1.shape[:2], np.bool_))
    return J[0].reshape(-1, N_PARAMS)


def identifiable_subset(
    geom: ArmGeometry, q: np.ndarray, hayati: bool = True, tol: float = RANK_TOL
) -> np.ndarray:
    """Sorted indices of the identifiable parameters for poses q (N, 6)."""
    return identifiable_subsets([geom], [q], hayati, tol)[0]


def identifiable_subsets(
    geoms: Sequence[ArmGeometry],
    qs: Sequence[np.ndarray],
    hayati: bool = True,
    tol: float = RANK_TOL,
) -> list[np.ndarray]:
    """identifiable_subset of every arm (poses qs[i] for geoms[i]). Arms of one robot and
    pose count share one Jacobian call and one stacked QR: a reset pays the calls' overhead
    once per group instead of once per arm, and each arm's matrices, R and subset are the
    ones it gets alone (LAPACK runs on each matrix of the stack in turn)."""
    if len(geoms) != len(qs):
        raise ValueError(f"{len(geoms)} arms but {len(qs)} pose sets")
    groups: dict[tuple[int, int], list[int]] = {}
    for i, (geom, q) in enumerate(zip(geoms, qs, strict=True)):
        groups.setdefault((id(geom.robot), len(q)), []).append(i)
    out: list[np.ndarray] = [np.empty(0, dtype=np.int64)] * len(geoms)
    memo = arm_list_memo.arms_memo(geoms)
    for members in groups.values():
        key = ("identifiability", tuple(members), hayati)
        if key not in memo:  # the group's columns and tables: the arms' alone
            memo[key] = _group_tables([geoms[i] for i in members], hayati)
        cand, scale, table = memo[key]
        q = np.stack([np.ascontiguousarray(qs[i], dtype=float) for i in members])
        x = np.zeros((len(members), N_PARAMS))
        J, _ = kin_kernels.jacobian(*table, x, q, 0, np.ones(q.shape[:2], np.bool_))
        J = J.reshape(len(members), -1, N_PARAMS)[:, :, cand] * scale
        J = J / np.maximum(np.linalg.norm(J, axis=1, keepdims=True), 1e-300)
        R = np.ascontiguousarray(np.linalg.qr(J, mode="r"))
        for k, i in enumerate(members):
            out[i] = np.sort(cand[_pivot_columns(R[k], float(tol), TIE_TOL)])
    return out


def _group_tables(
    geoms: Sequence[ArmGeometry], hayati: bool
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """Arms of one robot: its candidate columns, their typical scales and the arms' stacked
    kinematic tables (pose_kernels.arm_table), read by every episode's analysis."""
    cand = np.flatnonzero(candidate_mask(geoms[0].robot, hayati))
    tables = [pose_kernels.arm_table(g) for g in geoms]
    return cand, typical_scale()[cand], tuple(np.stack(c) for c in zip(*tables, strict=True))


@nb.njit(cache=True, nogil=True)
def _pivot_columns(R: np.ndarray, tol: float, tie: float) -> np.ndarray:
    """Columns of J kept by QR with column pivoting, worked on R of J = QR (its columns have
    J's norms and inner products; modified Gram-Schmidt, twice, in place): each step takes
    the column with the largest norm orthogonal to those already taken, until that norm
    falls below tol x the first. Norms within `tie` of the largest count as equal and the
    lowest column wins: of two exactly dependent parameters (j1 dd and base z) the choice
    is then a property of the model, not of the last bit of the poses (LAPACK's pivot
    breaks such ties by rounding).

    R is upper triangular, so column c is zero below row c until a taken column's rows are
    subtracted from it: the sums stop at the last row any column can be nonzero in. A sum
    that starts at +0 and skips (or adds) exact-zero terms is the same sum, so every norm,
    dot and pick is what the loops over all rows give. Four columns are worked at a time,
    each its own sum in row order: the same numbers, with four additions in flight instead
    of one. A non-finite R, or a pivot norm whose inverse overflows, would turn the zero
    terms into NaN: then every row is worked. R must be upper triangular (QR's R, as
    identifiable_subsets passes it) and 0 <= tie < 1."""
    m, L = R.shape
    taken = np.zeros(L, dtype=np.bool_)
    chosen = np.empty(L, dtype=np.int64)
    norms = np.empty(L)
    open_cols = np.empty(L, dtype=np.int64)
    rows = 1 if np.isfinite(R).all() else m  # rows that can be nonzero in an open column
    count = 0
    first = 0.0
    for _ in range(L):
        n_open = 0
        for c in range(L):
            if not taken[c]:
                open_cols[n_open] = c
                n_open += 1
        height = m if rows == m else min(max(open_cols[n_open - 1] + 1, rows), m)
        _column_norms(R, open_cols, n_open, height, norms)
        top = 0.0
        for k in range(n_open):
            top = max(top, norms[open_cols[k]])
        if count == 0:
            first = top
        if top <= tol * first or top == 0.0:
            break
        pick = -1
        for k in range(n_open):
            c = open_cols[k]
            if norms[c] >= top * (1.0 - tie):
                pick = c
                break
        taken[pick] = True
        chosen[count] = pick
        count += 1
        inv = 1.0 / norms[pick]
        if not np.isfinite(inv):
            rows = m
        rows = m if rows == m else min(max(rows, pick + 1), m)
        n_left = 0
        for k in range(n_open):
            if open_cols[k] != pick:
                open_cols[n_left] = open_cols[k]
                n_left += 1
        _subtract_projections(R, pick, inv, open_cols, n_left, rows)
    return chosen[:count].copy()


@nb.njit(cache=True, nogil=True)
def _column_norms(R, cols, n, height, out):
    """out[c] = sqrt(sum_i R[i, c]^2) over rows < height for the n columns cols[:n]."""
    k = 0
    while k + 4 <= n:
        c0, c1, c2, c3 = cols[k], cols[k + 1], cols[k + 2], cols[k + 3]
        s0 = s1 = s2 = s3 = 0.0
        for i in range(height):
            s0 += R[i, c0] * R[i, c0]
            s1 += R[i, c1] * R[i, c1]
            s2 += R[i, c2] * R[i, c2]
            s3 += R[i, c3] * R[i, c3]
        out[c0], out[c1], out[c2], out[c3] = np.sqrt(s0), np.sqrt(s1), np.sqrt(s2), np.sqrt(s3)
        k += 4
    for j in range(k, n):
        c = cols[j]
        s = 0.0
        for i in range(height):
            s += R[i, c] * R[i, c]
        out[c] = np.sqrt(s)


@nb.njit(cache=True, nogil=True)
def _subtract_projections(R, pick, inv, cols, n, rows):
    """Each column of cols[:n] loses its component along column `pick` (norm 1 / inv),
    twice, over rows < rows (column pick is zero below)."""
    k = 0
    while k + 4 <= n:
        c0, c1, c2, c3 = cols[k], cols[k + 1], cols[k + 2], cols[k + 3]
        for _rep in range(2):
            d0 = d1 = d2 = d3 = 0.0
            for i in range(rows):
                w = R[i, pick] * inv
                d0 += w * R[i, c0]
                d1 += w * R[i, c1]
                d2 += w * R[i, c2]
                d3 += w * R[i, c3]
            for i in range(rows):
                p = R[i, pick]
                R[i, c0] -= d0 * p * inv
                R[i, c1] -= d1 * p * inv
                R[i, c2] -= d2 * p * inv
                R[i, c3] -= d3 * p * inv
        k += 4
    for j in range(k, n):
        c = cols[j]
        for _rep in range(2):
            dot = 0.0
            for i in range(rows):
                dot += R[i, pick] * inv * R[i, c]
            for i in range(rows):
                R[i, c] -= dot * R[i, pick] * inv


def observability(J_scaled: np.ndarray) -> dict[str, float]:
    """Observability indices O1-O4 of a column-scaled identification Jacobian (m x L)."""
    s = np.linalg.svd(J_scaled, compute_uv=False)
    m, L = J_scaled.shape
    s = s[:L]
    o1 = float(np.exp(np.mean(np.log(np.maximum(s, 1e-300)))) / np.sqrt(m))
    return {
        "O1": o1,
        "O2": float(s[-1] / s[0]),
        "O3": float(s[-1]),
        "O4": float(s[-1] ** 2 / s[0]),
    }


# Its kernel reads nothing of these today; named so an edit there can never leave it stale.
depends_on(globals(), arm_list_memo, kinematics, params)
