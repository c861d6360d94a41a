"""Batched position-only inverse kinematics (damped least squares) on the nominal model.

Used to turn Cartesian targets (grid points, ISO cube poses, validation points) into joint
configurations. Orientation is left free, which spreads the wrist and helps observability.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells import pose_kernels
from fleetcal.cells.kinematics import ArmGeometry, chain, cross3
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS


def joint_jacobian(geom: ArmGeometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (N, 3) and d p / d q (N, 3, 6) of the nominal model."""
    c = chain(geom, np.zeros(N_PARAMS), q)
    p = c.point[0]
    z = c.rotations[0, :, :N_JOINTS, :, 2]
    o = c.origins[0, :, :N_JOINTS]
    J = cross3(z, p[:, None, :] - o) * geom.robot.sign[None, :, None]
    return p, np.swapaxes(J, 1, 2)


def solve_positions(
    geom: ArmGeometry,
    targets: np.ndarray,
    q0: np.ndarray,
    iterations: int = 60,
    damping: float = 1e-3,
    tol_m: float = 1e-7,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint configurations (N, 6) reaching targets (N, 3) from q0; second value: converged.

    Damped least squares on joint_jacobian's equations, every target stepping until all are
    within tol_m, each step capped at 0.5 rad; compiled (pose_kernels.solve_positions)."""
    rb = geom.robot
    q, err = pose_kernels.solve_positions(
        *pose_kernels.arm_table(geom),
        np.ascontiguousarray(rb.lower, dtype=float),
        np.ascontiguousarray(rb.upper, dtype=float),
        np.ascontiguousarray(targets, dtype=float).reshape(-1, 3),
        np.ascontiguousarray(q0, dtype=float).reshape(-1, N_JOINTS),
        int(iterations),
        float(damping),
        float(tol_m),
    )
    return q, err < 1e-5
