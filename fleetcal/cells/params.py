"""Layout of the geometric error-parameter vector shared by the twin and every estimator.

x is a deviation from the nominal model, in SI units:
  per joint j (5 each): dtheta, dd, da, dalpha, dbeta   -> indices 5j .. 5j+4
  base frame (6): dx, dy, dz, drx, dry, drz             -> 30 .. 35
  tool point (3): dpx, dpy, dpz (flange frame)          -> 36 .. 38
dbeta (Hayati) is a candidate only on joints whose axis is parallel to the next one.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.robot import N_JOINTS, Robot

PER_JOINT = ("dtheta", "dd", "da", "dalpha", "dbeta")
BASE = ("base_dx", "base_dy", "base_dz", "base_rx", "base_ry", "base_rz")
TOOL = ("tool_dx", "tool_dy", "tool_dz")
N_PARAMS = N_JOINTS * len(PER_JOINT) + len(BASE) + len(TOOL)  # 39
BASE_SLICE = slice(30, 36)
TOOL_SLICE = slice(36, 39)
ANGULAR = np.array(
    [k in (0, 3, 4) for _ in range(N_JOINTS) for k in range(5)]
    + [False] * 3
    + [True] * 3
    + [False] * 3
)


def index(joint: int, name: str) -> int:
    """Index of a per-joint parameter; joint is 0-based."""
    return joint * len(PER_JOINT) + PER_JOINT.index(name)


def names() -> list[str]:
    out = [f"j{j + 1}_{n}" for j in range(N_JOINTS) for n in PER_JOINT]
    return out + list(BASE) + list(TOOL)


def candidate_mask(robot: Robot, hayati: bool = True) -> np.ndarray:
    """Parameters an estimator may touch before the identifiability analysis."""
    mask = np.ones(N_PARAMS, dtype=bool)
    parallel = set(robot.parallel_joints) if hayati else set()
    beta = mask[: N_JOINTS * len(PER_JOINT)].reshape(N_JOINTS, len(PER_JOINT))  # a view
    beta[:, PER_JOINT.index("dbeta")] = [j in parallel for j in range(N_JOINTS)]
    return mask


def typical_scale(length_m: float = 1e-3, angle_rad: float = 1e-3) -> np.ndarray:
    """Column scaling for the identification Jacobian: 1 mm per length, 1 mrad per angle."""
    return np.where(ANGULAR, angle_rad, length_m)
