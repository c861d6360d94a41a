"""Pose libraries: the reachable configurations and IK solutions that pose programs draw
from, built once per (arm type, region) and shared by every episode and every arm of that type.

Why: a fresh rejection sample (about 2 % of uniform joint draws reach a typical region) and
fresh IK per episode cost tens of ms per arm, most of a cell's reset. Configurations are
relative to the arm's base (the region and the floor test are in the base frame), so the
mount does not matter and 64 UR5s share one library. Per episode a program only picks by
index (poses.sample_in_region, poses.reach_targets).

A library is a pure function of its key: its generator is seeded from the key's digest and it
grows a fixed CHUNK of draws at a time, so a cached and a freshly built library hold the same
configurations bit for bit, in any process.
"""

from __future__ import annotations

import hashlib

import numpy as np

from fleetcal.cells import pose_kernels
from fleetcal.cells.inverse_kinematics import solve_positions
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import Robot
from fleetcal.cells.scenario_schema import Region

SAMPLES = 20000
MAX_ROUNDS = 8  # a region must be reached within SAMPLES * MAX_ROUNDS uniform draws
CHUNK = 5000  # draws tested at a time
POOL = 4096  # configurations a request of n <= POOL picks from
IK_SEEDS = 16  # nearest library configurations tried as IK starts per target
IK_KEEP = 8  # IK solutions kept per target (an episode picks one)
JOINT_SPAN = np.pi  # sample within +-180 deg even where the limits allow more
FLOOR_MARGIN_M = 0.05

_pools: dict[bytes, RegionPool] = {}
_solutions: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def clear() -> None:
    """Forget every library (tests compare a cached and a fresh build)."""
    _pools.clear()
    _solutions.clear()


def _key(robot: Robot, region: Region, scale: float, *extra: np.ndarray) -> bytes:
    h = _robot_hash(robot).copy()
    for v in (region.center_m, region.size_m, [scale], *extra):
        h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


def digest(robot: Robot, region: Region, scale: float, *extra: np.ndarray) -> bytes:
    """A library's key, with `extra` arrays: the key of anything computed from a library."""
    return _key(robot, region, scale, *extra)


_robot_hashes: dict[int, tuple[Robot, object]] = {}


def _robot_hash(robot: Robot):
    """The key's hash fed with what a library depends on of the robot (DH table, signs,
    limits, tool point), kept per robot object (held here, so its id cannot be reused)."""
    hit = _robot_hashes.get(id(robot))
    if hit is not None and hit[0] is robot:
        return hit[1]
    h = hashlib.blake2b(digest_size=16)
    for v in (robot.a, robot.d, robot.alpha, robot.offset, robot.sign, robot.lower, robot.upper,
              robot.tool_point):  # fmt: skip
        h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    _robot_hashes[id(robot)] = (robot, h)
    return h


class RegionPool:
    """Configurations of one arm type whose tool point lies in region (scaled) and whose
    frames 2..6 stay above the base plane, in the order a fixed stream of uniform joint
    draws accepts them."""

    def __init__(self, robot: Robot, region: Region, scale: float, key: bytes) -> None:
        self.geom = ArmGeometry.mounted(robot)
        self.table = pose_kernels.arm_table(self.geom)
        self.lo = np.maximum(robot.lower, -JOINT_SPAN)
        self.span = np.minimum(robot.upper, JOINT_SPAN) - self.lo
        self.center = np.ascontiguousarray(region.center_m, dtype=float)
        self.size = np.asarray(region.size_m, dtype=float) * scale
        self.half = np.ascontiguousarray(self.size / 2)
        self.rng = np.random.default_rng(int.from_bytes(key[:8], "little"))
        self.q = np.empty((0, 6))
        self.drawn = 0

    def first(self, count: int) -> np.ndarray:
        """The first `count` configurations (fewer if the draws run out first)."""
        parts = [self.q]
        total = len(self.q)
        while total < count and self.drawn < SAMPLES * MAX_ROUNDS:
            q = self.lo + self.span * self.rng.random((CHUNK, 6))
            keep, hits = pose_kernels.region_mask(
                *self.table, q, self.center, self.half, FLOOR_MARGIN_M, CHUNK
            )
            parts.append(q[keep])
            total += int(hits)
            self.drawn += CHUNK
        if len(parts) > 1:
            self.q = np.concatenate(parts)
        return self.q[:count]


def region_pool(robot: Robot, region: Region, scale: float = 1.0) -> RegionPool:
    key = _key(robot, region, scale)
    pool = _pools.get(key)
    if pool is None:
        pool = _pools[key] = RegionPool(robot, region, scale, key)
    return pool


def target_solutions(
    robot: Robot, region: Region, targets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """IK solutions (K, IK_KEEP, 6) for targets (K, 3) in the base frame and how many of
    each were found (K,): damped least squares from the IK_SEEDS library configurations
    (region scaled 1.2) whose tool points are nearest the target, kept in that order."""
    targets = np.ascontiguousarray(targets, dtype=float)
    key = _key(robot, region, 1.2, targets)
    hit = _solutions.get(key)
    if hit is not None:
        return hit
    pool = region_pool(robot, region, 1.2)
    seeds = pool.first(POOL)
    K = len(targets)
    sol = np.zeros((K, IK_KEEP, 6))
    counts = np.zeros(K, dtype=int)
    if len(seeds):
        p = pose_kernels.tool_points(*pool.table, seeds)
        near = np.argsort(np.linalg.norm(targets[:, None] - p[None], axis=2), axis=1)
        near = near[:, :IK_SEEDS]
        tries = near.shape[1]
        q, ok = solve_positions(pool.geom, np.repeat(targets, tries, axis=0), seeds[near.ravel()])
        q, ok = q.reshape(K, tries, 6), ok.reshape(K, tries)
        for k in range(K):
            good = q[k, ok[k]][:IK_KEEP]
            sol[k, : len(good)] = good
            counts[k] = len(good)
    _solutions[key] = (sol, counts)
    return sol, counts
