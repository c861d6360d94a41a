"""Link shapes, written once: the MJCF twin and the FCL world both build from these capsules."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.robot import N_JOINTS, Robot

MIN_SEGMENT_M = 1e-4


@dataclass(frozen=True)
class LinkCapsule:
    """Capsule of link j (1-based, j = 1..6) in the frame of MuJoCo body `link{j}`.

    The body frame is the DH frame j-1 turned by theta_j, so the next joint origin sits at
    (a_j, 0, d_j). p0/p1 are the capsule's segment end points; a zero-length link is a sphere.
    """

    link: int
    p0: np.ndarray
    p1: np.ndarray
    radius: float
    mass: float

    @property
    def length(self) -> float:
        """Full segment length (FCL's capsule length; MuJoCo's size is half of it)."""
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def is_sphere(self) -> bool:
        return self.length < MIN_SEGMENT_M


def link_capsules(robot: Robot) -> list[LinkCapsule]:
    out = []
    for j in range(N_JOINTS):
        p1 = np.array([robot.a[j], 0.0, robot.d[j]])
        out.append(
            LinkCapsule(
                j + 1, np.zeros(3), p1, float(robot.link_radii[j]), float(robot.link_masses[j])
            )
        )
    return out
