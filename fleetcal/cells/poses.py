"""Measurement pose programs: static points, a workspace grid, a production trajectory.

Each program is fixed at episode start from its own generator, so every calibrator measures
exactly the same poses. `poses_for(k)` gives iteration k's joint configurations and, for the
trajectory, the joint velocities/accelerations and the payload carried at each sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from fleetcal.cells import pose_kernels
from fleetcal.cells.inverse_kinematics import solve_positions
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import Robot
from fleetcal.cells.scenario_schema import PosesSection, Region

SAMPLES = 20000
MAX_ROUNDS = 8
CHUNK = 5000  # rows drawn and tested at a time within a round
JOINT_SPAN = np.pi  # sample within +-180 deg even where the limits allow more
FLOOR_MARGIN_M = 0.05
TRAJECTORY_CYCLE_S = 10.0


class UnreachableRegionError(ValueError):
    """The region holds too few reachable configurations for the requested poses."""


@dataclass(frozen=True)
class PoseBatch:
    q: np.ndarray  # (N, 6)
    qvel: np.ndarray | None
    qacc: np.ndarray | None
    payload_kg: np.ndarray | None  # (N,) payload carried at each sample (trajectory)


def default_region(robot: Robot) -> Region:
    return Region(center_m=tuple(robot.workspace_center), size_m=tuple(robot.workspace_size))


def _region_world(geom: ArmGeometry, region: Region, scale: float) -> tuple[np.ndarray, np.ndarray]:
    center = geom.base_position + geom.base_rotation @ np.asarray(region.center_m)
    return center, np.asarray(region.size_m) * scale


def sample_in_region(
    geom: ArmGeometry, region: Region, n: int, rng: np.random.Generator, scale: float = 1.0
) -> np.ndarray:
    """n joint configurations whose tool point lies in the region and whose links stay above
    the base plane. Drawn by rejection from uniform joint samples (diverse wrist poses), in
    rounds of SAMPLES up to MAX_ROUNDS.

    A round is drawn CHUNK rows at a time and tested by pose_kernels.region_mask until n
    are accepted; the rest of the round is skipped on the generator (_skip_doubles), so the
    result and the generator's next draws are those of testing every round in full."""
    rb = geom.robot
    lo, hi = np.maximum(rb.lower, -JOINT_SPAN), np.minimum(rb.upper, JOINT_SPAN)
    span = hi - lo  # rng.uniform(lo, hi) is lo + (hi - lo) * rng.random(), element by element
    center, size = _region_world(geom, region, scale)
    half = np.ascontiguousarray(size / 2, dtype=float)
    center = np.ascontiguousarray(center, dtype=float)
    table = pose_kernels.arm_table(geom)
    found: list[np.ndarray] = []
    total = 0
    for _ in range(MAX_ROUNDS):
        drawn = 0
        while drawn < SAMPLES and total < n:
            rows = min(CHUNK, SAMPLES - drawn)
            q = lo + span * rng.random((rows, 6))
            keep, hits = pose_kernels.region_mask(
                *table, q, center, half, FLOOR_MARGIN_M, n - total
            )
            found.append(q[keep])
            total += int(hits)
            drawn += rows
        if total >= n:
            _skip_doubles(rng, (SAMPLES - drawn) * 6)
            return np.concatenate(found)[:n]
    raise UnreachableRegionError(
        f"only {total} of {SAMPLES * MAX_ROUNDS} sampled configurations reach the region "
        f"(centre {[round(float(v), 3) for v in region.center_m]} m, size "
        f"{[round(float(v), 3) for v in size]} m in the base frame); {n} needed"
    )


def _skip_doubles(rng: np.random.Generator, count: int) -> None:
    """Move rng on as if `count` doubles had been drawn. PCG64 jumps ahead (one 64-bit step
    per double) and keeps its buffered 32-bit half, which drawing doubles leaves alone;
    other bit generators draw and discard."""
    if count <= 0:
        return
    bg = rng.bit_generator
    if not isinstance(bg, np.random.PCG64 | np.random.PCG64DXSM):
        rng.random(count)
        return
    before = bg.state
    bg.advance(count)
    after = bg.state
    after["has_uint32"], after["uinteger"] = before["has_uint32"], before["uinteger"]
    bg.state = after


def _lattice(center: np.ndarray, size: np.ndarray, rot: np.ndarray, count: int) -> np.ndarray:
    n = max(2, round(count ** (1 / 3)))
    axes = [np.linspace(-s / 2, s / 2, n) for s in size * 0.9]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return center + g @ rot.T


def iso_cube_targets(geom: ArmGeometry, region: Region) -> np.ndarray:
    """ISO 9283 P1..P5: the cube centre and four points on its diagonal plane, 10 % in from the
    corners, for a cube of side 0.8 x the region's smallest edge."""
    center, size = _region_world(geom, region, 1.0)
    half = 0.8 * float(np.min(size)) / 2
    corners = np.array([[1, 1, 1], [1, -1, -1], [-1, -1, -1], [-1, 1, 1]], float) * half * 0.8
    pts = np.vstack([[0.0, 0.0, 0.0], corners])
    return center + pts @ geom.base_rotation.T


def reach_targets(
    geom: ArmGeometry,
    targets: np.ndarray,
    region: Region,
    rng: np.random.Generator,
    min_reached: int | None = None,
    attempts: int = 6,
) -> np.ndarray:
    """IK for each target, started from the nearest sampled configurations in the region
    (the next nearest on failure, up to `attempts`). Unreached targets are dropped while at
    least `min_reached` remain (all by default)."""
    seeds = sample_in_region(geom, region, 200, rng, scale=1.2)
    p = pose_kernels.tool_points(*pose_kernels.arm_table(geom), seeds)
    order = np.argsort(np.linalg.norm(targets[:, None] - p[None], axis=2), axis=1)
    q = np.zeros((len(targets), 6))
    ok = np.zeros(len(targets), dtype=bool)
    for k in range(min(attempts, len(seeds))):
        todo = np.flatnonzero(~ok)
        if len(todo) == 0:
            break
        q_try, ok_try = solve_positions(geom, targets[todo], seeds[order[todo, k]])
        q[todo[ok_try]] = q_try[ok_try]
        ok[todo[ok_try]] = True
    need = len(targets) if min_reached is None else min_reached
    if int(ok.sum()) < need:
        raise UnreachableRegionError(
            f"{int(np.sum(~ok))} of {len(targets)} targets are out of reach ({need} needed)"
        )
    return q[ok]


class PoseProgram:
    """Which poses each iteration measures (see module docstring)."""

    def __init__(
        self, geom: ArmGeometry, spec: PosesSection, region: Region, rng: np.random.Generator
    ) -> None:
        self.spec = spec
        self.region = region
        self.geom = geom
        self.per_iteration = spec.per_iteration
        self._offsets = np.arange(spec.per_iteration)
        self._spline: CubicSpline | None = None
        if spec.program == "static":
            self.poses = sample_in_region(geom, region, spec.count, rng)
        elif spec.program == "grid":
            center, size = _region_world(geom, region, 1.0)
            targets = _lattice(center, size, geom.base_rotation, spec.count)
            q = reach_targets(
                geom, targets, region, rng, min_reached=max(spec.per_iteration, len(targets) // 2)
            )
            self.poses = q[rng.permutation(len(q))]
        else:
            waypoints = sample_in_region(geom, region, max(4, min(spec.count, 12)), rng)
            loop = np.vstack([waypoints, waypoints[:1]])
            period = TRAJECTORY_CYCLE_S / max(spec.speed_scale, 1e-6)
            t = np.linspace(0.0, period, len(loop))
            self._spline = CubicSpline(t, loop, bc_type="periodic")
            self._period = period
            self.poses = waypoints

    def identification_poses(self) -> np.ndarray:
        """The configurations this program will ever measure (for identifiability)."""
        if self._spline is None:
            return self.poses
        return self._spline(np.linspace(0.0, self._period, 64, endpoint=False))

    def poses_for(self, k: int) -> PoseBatch:
        n = self.per_iteration
        if self._spline is None:
            idx = (k * n + self._offsets) % len(self.poses)
            return PoseBatch(self.poses[idx], None, None, None)
        # Production path: n samples spread over one cycle, phase shifted every iteration.
        phase = (k * 0.37) % 1.0
        t = ((np.arange(n) / n + phase) % 1.0) * self._period
        carrying = (t / self._period) < 0.5
        payload = np.where(carrying, self.spec.cycle_payload_kg, 0.0)
        if self.spec.speed_scale == 0:
            return PoseBatch(self._spline(t), None, None, payload)
        return PoseBatch(self._spline(t), self._spline(t, 1), self._spline(t, 2), payload)
