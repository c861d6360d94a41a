"""Which parameters a pose set can identify: QR with column pivoting on the scaled Jacobian.

Same idea as FIGAROH's base-parameter selection: scale each column to a typical magnitude,
pivot, and keep the columns whose R diagonal stays above a relative tolerance. With a
position-only tracker and an off-axis tool point a 6R arm yields 4R + 2P + 3 = 27.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from fleetcal.cells.kinematics import ArmGeometry, identification_jacobian
from fleetcal.cells.params import N_PARAMS, candidate_mask, typical_scale

RANK_TOL = 1e-6


def stacked_jacobian(geom: ArmGeometry, x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(3N, 39) Jacobian of one arm over N poses."""
    J = identification_jacobian(geom, x, q)[0]
    return J.reshape(-1, N_PARAMS)


def identifiable_subset(
    geom: ArmGeometry, q: np.ndarray, hayati: bool = True, tol: float = RANK_TOL
) -> np.ndarray:
    """Sorted indices of the identifiable parameters for poses q (N, 6)."""
    cand = np.flatnonzero(candidate_mask(geom.robot, hayati))
    J = stacked_jacobian(geom, np.zeros(N_PARAMS), q)[:, cand] * typical_scale()[cand]
    J = J / np.maximum(np.linalg.norm(J, axis=0), 1e-300)
    _, Rm, piv = scipy.linalg.qr(J, mode="economic", pivoting=True)
    diag = np.abs(np.diag(Rm))
    rank = int(np.sum(diag > tol * diag[0]))
    return np.sort(cand[piv[:rank]])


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
