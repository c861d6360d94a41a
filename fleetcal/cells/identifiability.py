"""Which parameters a pose set can identify: QR with column pivoting on the scaled Jacobian.

Same idea as FIGAROH's base-parameter selection: scale each column to a typical magnitude,
pivot, and keep the columns whose R diagonal stays above a relative tolerance. With a
position-only tracker and an off-axis tool point a 6R arm yields 4R + 2P + 3 = 27.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np

from fleetcal.cells import kin_kernels, pose_kernels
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
    for members in groups.values():
        cand = np.flatnonzero(candidate_mask(geoms[members[0]].robot, hayati))
        tables = [pose_kernels.arm_table(geoms[i]) for i in members]
        table = tuple(np.stack(column) for column in zip(*tables, strict=True))
        q = np.stack([np.ascontiguousarray(qs[i], dtype=float) for i in members])
        x = np.zeros((len(members), N_PARAMS))
        J, _ = kin_kernels.jacobian(*table, x, q, 0, np.ones(q.shape[:2], np.bool_))
        J = J.reshape(len(members), -1, N_PARAMS)[:, :, cand] * typical_scale()[cand]
        J = J / np.maximum(np.linalg.norm(J, axis=1, keepdims=True), 1e-300)
        R = np.ascontiguousarray(np.linalg.qr(J, mode="r"))
        for k, i in enumerate(members):
            out[i] = np.sort(cand[_pivot_columns(R[k], float(tol), TIE_TOL)])
    return out


@nb.njit(cache=True, nogil=True)
def _pivot_columns(R: np.ndarray, tol: float, tie: float) -> np.ndarray:
    """Columns of J kept by QR with column pivoting, worked on R of J = QR (its columns have
    J's norms and inner products; modified Gram-Schmidt, twice, in place): each step takes
    the column with the largest norm orthogonal to those already taken, until that norm
    falls below tol x the first. Norms within `tie` of the largest count as equal and the
    lowest column wins: of two exactly dependent parameters (j1 dd and base z) the choice
    is then a property of the model, not of the last bit of the poses (LAPACK's pivot
    breaks such ties by rounding)."""
    m, L = R.shape
    taken = np.zeros(L, dtype=np.bool_)
    chosen = np.empty(L, dtype=np.int64)
    norms = np.empty(L)
    count = 0
    first = 0.0
    for _ in range(L):
        top = 0.0
        for c in range(L):
            if not taken[c]:
                s = 0.0
                for i in range(m):
                    s += R[i, c] * R[i, c]
                norms[c] = np.sqrt(s)
                top = max(top, norms[c])
        if count == 0:
            first = top
        if top <= tol * first or top == 0.0:
            break
        pick = -1
        for c in range(L):
            if not taken[c] and norms[c] >= top * (1.0 - tie):
                pick = c
                break
        taken[pick] = True
        chosen[count] = pick
        count += 1
        inv = 1.0 / norms[pick]
        for c in range(L):
            if taken[c]:
                continue
            for _rep in range(2):
                dot = 0.0
                for i in range(m):
                    dot += R[i, pick] * inv * R[i, c]
                for i in range(m):
                    R[i, c] -= dot * R[i, pick] * inv
    return chosen[:count].copy()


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
