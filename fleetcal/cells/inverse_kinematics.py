"""Batched position-only inverse kinematics (damped least squares) on the nominal model.

Used to turn Cartesian targets (grid points, ISO cube poses, validation points) into joint
configurations. Orientation is left free, which spreads the wrist and helps observability.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry, chain
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS


def joint_jacobian(geom: ArmGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) and d p / d q (N, 3, 6) of the nominal model."""
    c = chain(geom, np.zeros(N_PARAMS), q)
    p = c.point[0]
    z = c.rotations[0, :, :N_JOINTS, :, 2]
    o = c.origins[0, :, :N_JOINTS]
    J = np.cross(z, p[:, None, :] - o) * geom.robot.sign[None, :, None]
    return p, np.swapaxes(J, 1, 2)


def solve_positions(
    geom: ArmGeometry,
    targets: np.ndarray,
    q0: np.ndarray,
    iterations: int = 60,
    damping: float = 1e-3,
    tol_m: float = 1e-7,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint configurations (N, 6) reaching targets (N, 3) from q0; second value: converged."""
    rb = geom.robot
    q = np.clip(np.array(q0, float), rb.lower, rb.upper)
    for _ in range(iterations):
        p, J = joint_jacobian(geom, q)
        err = targets - p
        if np.all(np.linalg.norm(err, axis=1) < tol_m):
            break
        JJt = J @ np.swapaxes(J, 1, 2) + damping**2 * np.eye(3)
        dq = np.einsum("nji,nj->ni", J, np.linalg.solve(JJt, err[..., None])[..., 0])
        step = np.linalg.norm(dq, axis=1, keepdims=True)
        dq *= np.minimum(1.0, 0.5 / np.maximum(step, 1e-12))
        q = np.clip(q + dq, rb.lower, rb.upper)
    p, _ = joint_jacobian(geom, q)
    return q, np.linalg.norm(targets - p, axis=1) < 1e-5
