"""The cell's shared workspace in python-fcl: which commanded poses collide, how much room is
left, and whether the tracker can see the reflector.

Every arm's links are the capsules of `geometry.link_capsules` (the shapes the MJCF twin is
built from) posed by the NOMINAL kinematics at the commanded joints: the planner checks what
it commands, it does not know the true geometry. Slot n of every arm is one instant of the
cell (all arms move at once), so arm-arm checks pair slot n with slot n.

Cost model (why it scales): a numpy sweep over the arms' bounding boxes picks the pairs that
can matter. Arm-arm clearance and sight lines are capsule against capsule, so they go to one
compiled call (capsule_kernels: segment distances minus radii, FCL's own formula) that runs
the branch and bound per arm (nearest box first, stop once the next box is farther than the
best distance): each arm looks at its few neighbours, not at every arm. Obstacles stay in
FCL (each arm's links in a DynamicAABBTreeCollisionManager), queried only where an
obstacle's box is nearer than the arm clearance already found. Clearance is exact below
`clearance_cap_m`. Results are memoised per slot, on the commanded joints of every arm at
that instant: static and grid programs repeat their poses, and a grid program's instants
recur every few iterations even where the whole step's pose set recurs only once a cycle
(27 poses, 8 a step: every 27 steps).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import fcl
import numpy as np

from fleetcal.cells import capsule_kernels
from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.geometry import link_capsules
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.scenario_schema import Obstacle

CLEARANCE_CAP_M = 2.0  # beyond this the clearance is reported as the cap (the obs caps it too)
BEAM_RADIUS_M = 0.002  # laser beam + reflector aperture, a thin capsule
SUPPORT_TOL_M = 1e-3  # an obstacle's top this far above the mounting plane still carries the arm
CACHE_ENTRIES = 4096  # memoised slots (keyed by every arm's commanded joints at the instant)


@dataclass
class WorkspaceStats:
    """Counters for the benchmark: how much reached FCL."""

    checks: int = 0
    slots: int = 0  # instants checked (a check of q (A, N, 6) checks N)
    cache_hits: int = 0  # of those, answered by the memo
    distance_queries: int = 0
    beam_queries: int = 0
    poses_moved: int = 0


class CollisionWorld:
    """Implements cell_sim.WorkspaceChecker: check(q (A, N, 6)) -> collides, clearance, occluded."""

    def __init__(
        self,
        arms: Sequence[ArmGeometry],
        obstacles: Sequence[Obstacle] = (),
        tracker_position: Sequence[float] = (2.5, 0.0, 1.0),
        min_clearance_m: float = 0.02,
        clearance_cap_m: float = CLEARANCE_CAP_M,
        beam_radius_m: float = BEAM_RADIUS_M,
        cache_entries: int = CACHE_ENTRIES,
    ) -> None:
        self._init_args = dict(
            arms=list(arms),
            obstacles=list(obstacles),
            tracker_position=tuple(float(v) for v in tracker_position),
            min_clearance_m=min_clearance_m,
            clearance_cap_m=clearance_cap_m,
            beam_radius_m=beam_radius_m,
            cache_entries=cache_entries,
        )
        self.arms = list(arms)
        self.stack = ArmStack(self.arms)
        self.min_clearance = float(min_clearance_m)
        self.cap = float(clearance_cap_m)
        self.beam_radius = float(beam_radius_m)
        self.tracker = np.asarray(tracker_position, float)
        self.stats = WorkspaceStats()
        # slot key -> clearances (A,) then sight lines blocked (A,) as 1.0 / 0.0
        self._cache: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self._cache_entries = int(cache_entries)
        caps = [link_capsules(g.robot) for g in self.arms]
        self.radii = np.array([[c.radius for c in cs] for cs in caps])  # (A, 6)
        self._sphere = np.array([[c.is_sphere for c in cs] for cs in caps])  # (A, 6)
        # Rotation about y taking the capsule's local z to its segment (a_j, 0, d_j).
        lengths = np.array([[c.length for c in cs] for cs in caps])
        ends = np.array([[c.p1 for c in cs] for cs in caps])  # (A, 6, 3)
        safe = np.where(lengths > 0, lengths, 1.0)
        self._sin_phi = np.where(lengths > 0, ends[..., 0] / safe, 0.0)
        self._cos_phi = np.where(lengths > 0, ends[..., 2] / safe, 1.0)
        self.shapes: list[list[fcl.CollisionGeometry]] = []
        self.links: list[list[fcl.CollisionObject]] = []
        self.managers: list[fcl.DynamicAABBTreeCollisionManager] = []
        for cs in caps:
            shapes = [
                fcl.Sphere(c.radius) if c.is_sphere else fcl.Capsule(c.radius, c.length) for c in cs
            ]
            objs = [fcl.CollisionObject(g, fcl.Transform()) for g in shapes]
            self.shapes.append(shapes)
            mgr = fcl.DynamicAABBTreeCollisionManager()
            mgr.registerObjects(objs)
            mgr.setup()
            self.links.append(objs)
            self.managers.append(mgr)
        self.obstacle_objects = [
            fcl.CollisionObject(
                fcl.Box(*o.size_m), fcl.Transform(np.eye(3), np.asarray(o.center_m, float))
            )
            for o in obstacles
        ]
        c = np.array([o.center_m for o in obstacles], float).reshape(-1, 3)
        h = np.array([o.size_m for o in obstacles], float).reshape(-1, 3) / 2
        self.obstacle_lo, self.obstacle_hi = c - h, c + h
        self.obstacle_manager = fcl.DynamicAABBTreeCollisionManager()
        if self.obstacle_objects:
            self.obstacle_manager.registerObjects(self.obstacle_objects)
            self.obstacle_manager.setup()
        # arm -> the obstacles it stands on (wholly behind its mounting plane): a table or
        # floor under the base, which the base column's end cap reaches into at every pose
        self.supports = [
            supporting_obstacles(g, self.obstacle_lo, self.obstacle_hi) for g in self.arms
        ]

    def __getstate__(self) -> dict:
        """FCL objects do not pickle: keep the constructor inputs, rebuild on unpickle (the
        memo cache starts empty; its results are a pure function of the poses)."""
        return {"init": self._init_args, "stats": self.stats}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["init"])
        self.stats = state["stats"]

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    # ---- geometry -------------------------------------------------------------------------

    def link_poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Segment end points p0, p1 (A, N, 6, 3), tool points (A, N, 3) and the capsules'
        quaternions (A, N, 6, 4) (w, x, y, z; local z onto the segment) for commanded joints
        q (A, N, 6) on the nominal geometry."""
        f = self.stack.frames(np.zeros((self.n_arms, N_PARAMS)), q)
        p0, p1 = f.origins[:, :, :N_JOINTS], f.origins[:, :, 1:]
        # Axis in the world: R_prev Rz(theta) (sin phi, 0, cos phi) = sin phi mid_x + cos phi z.
        z_prev = f.rotations[:, :, :N_JOINTS, :, 2]
        u = self._sin_phi[:, None, :, None] * f.mid_x + self._cos_phi[:, None, :, None] * z_prev
        return p0, p1, f.point, _z_to(u)

    def _move(self, arm: int, centres: np.ndarray, quats: list) -> None:
        for obj, t, qu in zip(self.links[arm], centres, quats, strict=True):
            obj.setQuatRotation(qu)
            obj.setTranslation(t)
        self.managers[arm].update()
        self.stats.poses_moved += 1

    # ---- queries --------------------------------------------------------------------------

    def _distance(self, a: int, b: int | None) -> float:
        """FCL minimum distance from arm a's links to arm b's (None: the obstacles)."""
        other = self.obstacle_manager if b is None else self.managers[b]
        data = fcl.DistanceData()
        self.managers[a].distance(other, data, fcl.defaultDistanceCallback)
        self.stats.distance_queries += 1
        return float(data.result.min_distance)

    def _obstacle_distance(self, a: int) -> float:
        """Arm a's distance to the obstacles, its base column (link 1) left out against the
        obstacles it stands on: that contact is how it is mounted, not what a pose does."""
        support = self.supports[a]
        if not support:
            return self._distance(a, None)
        best = np.inf
        for j, link in enumerate(self.links[a]):
            for k, obstacle in enumerate(self.obstacle_objects):
                if j == 0 and k in support:
                    continue
                result = fcl.DistanceResult()
                best = min(best, fcl.distance(link, obstacle, fcl.DistanceRequest(), result))
        self.stats.distance_queries += 1
        return float(best)

    def _beam_blocked(self, start: np.ndarray, end: np.ndarray, blockers: list[int]) -> bool:
        v = end - start
        length = float(np.linalg.norm(v))
        if length < 1e-9:
            return False
        beam = fcl.CollisionObject(
            fcl.Capsule(self.beam_radius, length),
            fcl.Transform(_z_to(v / length).tolist(), (start + end) / 2),
        )
        for b in blockers:
            self.stats.beam_queries += 1
            data = fcl.CollisionData()
            if b < 0:
                self.obstacle_manager.collide(beam, data, fcl.defaultCollisionCallback)
            else:
                self.managers[b].collide(beam, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                return True
        return False

    def check(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For commanded joints q (A, N, 6): collides (A, N) (clearance below the cell's
        min_clearance_m, contact included), clearance_m (A, N) to the nearest other arm or
        obstacle (capped), occluded (A, N) (beam from the tracker to the tool point hits
        another arm or an obstacle). Slot n depends on q[:, n] alone, so the memo answers
        slot by slot and only the slots it has not seen reach the kernels and FCL."""
        q = np.ascontiguousarray(q, dtype=float)
        N = q.shape[1]
        self.stats.checks += 1
        self.stats.slots += N
        if self._cache_entries <= 0 or N == 0:
            return self._check(q)
        rows = q.transpose(1, 0, 2).tobytes()
        size = len(rows) // N
        cache = self._cache
        keys, found, missing = [], [], []
        for n in range(N):
            key = rows[n * size : (n + 1) * size]
            hit = cache.get(key)
            if hit is None:
                missing.append(n)
            else:
                cache.move_to_end(key)
            keys.append(key)
            found.append(hit)
        self.stats.cache_hits += N - len(missing)
        if missing:
            sub = self._check(q if len(missing) == N else np.ascontiguousarray(q[:, missing]))
            # One row per slot: the arms' clearances, then their sight lines (0 or 1).
            packed = np.concatenate([sub[1], sub[2]]).T.copy()
            for j, n in enumerate(missing):
                found[n] = cache[keys[n]] = packed[j]
            while len(cache) > self._cache_entries:
                cache.popitem(last=False)
            if len(missing) == N:
                return sub
        packed, A = np.array(found), q.shape[0]  # (N, 2 A)
        clearance = np.ascontiguousarray(packed[:, :A].T)
        occluded = np.ascontiguousarray(packed[:, A:].T == 1.0)
        return clearance < self.min_clearance, clearance, occluded

    def _check(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A = q.shape[0]
        f = self.stack.frames(np.zeros((A, N_PARAMS)), q)
        clearance, occluded, obs_gap, beam_obs, pairs, beams = capsule_kernels.check_arms(
            f.origins, self._sphere, self.radii, f.point, self.tracker, self.beam_radius,
            self.cap, self.obstacle_lo, self.obstacle_hi,
        )  # fmt: skip
        self.stats.distance_queries += int(pairs)
        self.stats.beam_queries += int(beams)
        if not len(self.obstacle_lo):  # nothing but arms: the kernel's answer is all of it
            return clearance < self.min_clearance, clearance, occluded
        # Obstacles (any FCL shape): only where the box gap could beat the arm clearance.
        need = obs_gap < clearance
        if need.any():
            p0, p1, _, quats = self.link_poses(q)
            centres = (p0 + p1) / 2
            for n in np.flatnonzero(need.any(axis=0)).tolist():
                for a in np.flatnonzero(need[:, n]).tolist():
                    self._move(a, centres[a, n], quats[a, n].tolist())
                    d = max(self._obstacle_distance(a), 0.0)
                    clearance[a, n] = min(clearance[a, n], d)
        for a, n in np.argwhere(beam_obs & ~occluded).tolist():
            occluded[a, n] = self._beam_blocked(self.tracker, f.point[a, n], [-1])
        collides = clearance < self.min_clearance
        return collides, clearance, occluded


def supporting_obstacles(arm: ArmGeometry, lo: np.ndarray, hi: np.ndarray) -> frozenset[int]:
    """The obstacles (boxes lo, hi (K, 3)) wholly on the far side of the arm's mounting
    plane (base frame z <= SUPPORT_TOL_M at every corner): what the arm stands on."""
    out = set()
    for k in range(len(lo)):
        corners = np.array(
            [
                [x, y, z]
                for x in (lo[k, 0], hi[k, 0])
                for y in (lo[k, 1], hi[k, 1])
                for z in (lo[k, 2], hi[k, 2])
            ]
        )
        in_base = (corners - arm.base_position) @ arm.base_rotation  # rows: R^T (c - p)
        if (in_base[:, 2] <= SUPPORT_TOL_M).all():
            out.add(k)
    return frozenset(out)


def _z_to(u: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) (w, x, y, z) turning the z axis onto unit vectors u (..., 3)."""
    w = 1.0 + u[..., 2]
    flip = w < 1e-9  # u = -z: half turn about x
    q = np.stack([np.where(flip, 0.0, w), -u[..., 1], u[..., 0], np.zeros_like(w)], -1)
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def workspace_for(loaded: LoadedScenario) -> CollisionWorld | None:
    """The cell's FCL world; None for a lone arm with no obstacles (nothing to hit or block)."""
    cell = loaded.scenario.cell
    if len(loaded.arms) == 1 and not cell.obstacles:
        return None
    return CollisionWorld(
        loaded.arms,
        cell.obstacles,
        cell.tracker.position_m,
        cell.min_clearance_m,
    )
