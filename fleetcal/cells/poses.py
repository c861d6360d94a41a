"""Measurement pose programs: static points, a workspace grid, a production trajectory.

Each program is fixed at episode start from its own generator, so every calibrator measures
exactly the same poses; the reachable configurations and IK solutions it picks from are
computed once per arm type and region (pose_library). `poses_for(k)` gives iteration k's
joint configurations and, for the trajectory, the joint velocities/accelerations and the
payload carried at each sample.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fleetcal.cells import pose_library
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.pose_library import MAX_ROUNDS, POOL, SAMPLES
from fleetcal.cells.robot import Robot
from fleetcal.cells.scenario_schema import PosesSection, Region

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

TRAJECTORY_CYCLE_S = 10.0


class UnreachableRegionError(ValueError):
    """The region holds too few reachable configurations for the requested poses."""


@dataclass(frozen=True)
class PoseBatch:
    q: np.ndarray  # (N, 6)
    qvel: np.ndarray | None
    qacc: np.ndarray | None
    payload_kg: np.ndarray | None  # (N,) payload carried at each sample (trajectory)


_DEFAULT_REGIONS: dict[tuple, Region] = {}


def default_region(robot: Robot) -> Region:
    """The robot's workspace box (a validated Region is built once per box: a 64-arm
    reset asked for 64)."""
    key = (tuple(robot.workspace_center), tuple(robot.workspace_size))
    if key not in _DEFAULT_REGIONS:
        _DEFAULT_REGIONS[key] = Region(center_m=key[0], size_m=key[1])
    return _DEFAULT_REGIONS[key]


def sample_in_region(
    geom: ArmGeometry, region: Region, n: int, rng: np.random.Generator, scale: float = 1.0
) -> np.ndarray:
    """n distinct joint configurations whose tool point lies in the region and whose links
    stay above the base plane: picked by rng from the arm type's library (pose_library),
    itself a rejection sample of uniform joint draws (diverse wrist poses), so an episode
    draws from the same distribution as a fresh rejection sample would. A request picks
    among the first POOL x ceil(n / POOL) library entries."""
    q, idx = sample_indices_in_region(geom, region, n, rng, scale)
    return q[idx]


def sample_indices_in_region(
    geom: ArmGeometry, region: Region, n: int, rng: np.random.Generator, scale: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """sample_in_region as the library entries it picks from and the n indices it picks
    (the same draws): callers that keep something per library entry look it up by index."""
    pool = pose_library.region_pool(geom.robot, region, scale)
    q = pool.first(POOL * -(-n // POOL))
    if len(q) < n:
        raise UnreachableRegionError(
            f"only {len(q)} of {SAMPLES * MAX_ROUNDS} sampled configurations reach the region "
            f"(centre {[round(float(v), 3) for v in region.center_m]} m, size "
            f"{[round(float(v), 3) for v in pool.size]} m in the base frame); {n} needed"
        )
    return q, rng.choice(len(q), n, replace=False)


def _lattice(center, size, count: int) -> np.ndarray:
    """About `count` points on a cubic lattice over 90 % of the box (base frame); computed
    once per box and count (read-only)."""
    return _lattice_of(tuple(map(float, center)), tuple(map(float, size)), int(count))


@functools.lru_cache(maxsize=64)
def _lattice_of(center: tuple, size: tuple, count: int) -> np.ndarray:
    n = max(2, round(count ** (1 / 3)))
    axes = [np.linspace(-s / 2, s / 2, n) for s in np.asarray(size) * 0.9]
    g = np.asarray(center) + np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    g.flags.writeable = False
    return g


def iso_cube_targets(geom: ArmGeometry, region: Region) -> np.ndarray:
    """ISO 9283 P1..P5 in the arm's base frame: the cube centre and four points on its
    diagonal plane, 10 % in from the corners, for a cube of side 0.8 x the region's
    smallest edge. Computed once per box (read-only): every arm of every reset asks."""
    return _iso_cube_of(tuple(map(float, region.center_m)), tuple(map(float, region.size_m)))


@functools.lru_cache(maxsize=64)
def _iso_cube_of(center: tuple, size: tuple) -> np.ndarray:
    half = 0.8 * float(np.min(size)) / 2
    corners = np.array([[1, 1, 1], [1, -1, -1], [-1, -1, -1], [-1, 1, 1]], float) * half * 0.8
    p = np.asarray(center, dtype=float) + np.vstack([[0.0, 0.0, 0.0], corners])
    p.flags.writeable = False
    return p


def reach_targets(
    geom: ArmGeometry,
    targets: np.ndarray,
    region: Region,
    rng: np.random.Generator,
    min_reached: int | None = None,
    what: str = "targets",
) -> np.ndarray:
    """A joint configuration for each target (K, 3) in the base frame: one of the library's
    IK solutions for it (pose_library.target_solutions), picked by rng. Unreached targets
    are dropped while at least `min_reached` remain (all by default); `what` names the
    targets in the error."""
    sol, counts = pose_library.target_solutions(geom.robot, region, targets)
    ok = np.flatnonzero(counts > 0)
    need = len(targets) if min_reached is None else min_reached
    if len(ok) < need:
        raise UnreachableRegionError(
            f"{len(targets) - len(ok)} of {len(targets)} {what} are out of reach ({need} needed)"
        )
    return sol[ok, rng.integers(0, counts[ok])]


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
            targets = _lattice(np.asarray(region.center_m), np.asarray(region.size_m), spec.count)
            need = max(spec.per_iteration, len(targets) // 2)
            q = reach_targets(geom, targets, region, rng, need, "grid lattice points")
            self.poses = q[rng.permutation(len(q))]
        else:
            waypoints = sample_in_region(geom, region, max(4, min(spec.count, 12)), rng)
            loop = np.vstack([waypoints, waypoints[:1]])
            period = TRAJECTORY_CYCLE_S / max(spec.speed_scale, 1e-6)
            t = np.linspace(0.0, period, len(loop))
            # Imported here: scipy.interpolate is a third of every process's start-up, and
            # only trajectory programs need it.
            from scipy.interpolate import CubicSpline

            self._spline = CubicSpline(t, loop, bc_type="periodic")
            self._period = period
            self.poses = waypoints

    @property
    def cyclic(self) -> bool:
        """Iteration k measures poses[(k * n + i) % len(poses)], i < n (static and grid)."""
        return self._spline is None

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


def cyclic_table(programs: Sequence[PoseProgram]) -> tuple[np.ndarray, np.ndarray] | None:
    """Every arm's cyclic pose list zero-padded into one (A, L, 6) table and the lengths (A,),
    so one gather picks a cell's poses for iteration k (PoseProgram.poses_for, all arms at
    once); None unless every program is cyclic with the same poses per iteration."""
    if not programs or not all(p.cyclic for p in programs):
        return None
    if len({p.per_iteration for p in programs}) != 1:
        return None
    lengths = np.array([len(p.poses) for p in programs])
    table = np.zeros((len(programs), int(lengths.max()), 6))
    for a, p in enumerate(programs):
        table[a, : len(p.poses)] = p.poses
    return table, lengths
