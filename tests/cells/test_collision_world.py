"""The FCL shared workspace: shapes match the MJCF, collisions skip poses, blocked sight lines
lose points, clearance is the exact minimum distance, and the broadphase keeps work local."""

from __future__ import annotations

import fcl
import mujoco
import numpy as np
import pytest

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.collision_world import CollisionWorld, workspace_for
from fleetcal.cells.geometry import link_capsules
from fleetcal.cells.kinematics import ArmGeometry, chain
from fleetcal.cells.robot import load_robot
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.twin_model import TwinModel

UR5 = load_robot("ur5")
Q_ZERO = np.zeros(6)  # UR5 stretched along its base -x at shoulder height
Q_TURNED = np.array([np.pi, 0, 0, 0, 0, 0])  # stretched along +x
Q_REACH = np.array([np.pi, -1.0, 1.0, 0, 0, 0])
Q_UPRIGHT = np.array([0, -np.pi / 2, 0, 0, 0, 0])


def two_arm_text(b_position, tracker=(2.5, 0.0, 1.0), models=("ur5", "ur5")) -> str:
    return f"""
name: pair
seed: 5
iterations: 4
cell:
  robots:
    - {{id: r0, model: {models[0]}}}
    - {{id: r1, model: {models[1]}, base: {{position_m: {list(b_position)}}}}}
  tracker: {{position_m: {list(tracker)}}}
poses: {{program: static, count: 8, per_iteration: 2}}
validation: {{count: 4, iso_cycles: 2}}
calibrators: [{{name: lm, kind: lm}}]
"""


def _command(sim: CellSimulation, poses: list[np.ndarray]) -> None:
    """Replace each arm's measured poses by one chosen configuration."""
    for prog, q in zip(sim.programs, poses, strict=True):
        prog.poses = np.tile(q, (prog.per_iteration, 1))


def test_capsules_are_the_mjcf_capsules() -> None:
    """FCL capsule centre/axis/half-length equal MuJoCo's geoms on the nominal twin."""
    arms = [
        ArmGeometry.mounted(load_robot(m), (i, 0.2, 0.0), (0, 0, 30 * i))
        for i, m in enumerate(["ur5", "irb120"])
    ]
    world = CollisionWorld(arms)
    q = np.random.default_rng(0).uniform(-3, 3, (2, 3, 6))
    twin = TwinModel(arms, 3)
    twin.set_geometry_all(np.zeros((2, 39)), np.ones(2))
    twin.data.qpos[twin.qadr] = q
    mujoco.mj_kinematics(twin.model, twin.data)
    p0, p1, _, quat = world.link_poses(q)
    for a, geom in enumerate(arms):
        for j, cap in enumerate(link_capsules(geom.robot)):
            shape = world.shapes[a][j]
            assert shape.radius == pytest.approx(cap.radius)
            for s in range(3):
                gid = mujoco.mj_name2id(
                    twin.model, mujoco.mjtObj.mjOBJ_GEOM, f"arm{a}_s{s}/geom{j + 1}"
                )
                centre = twin.data.geom_xpos[gid]
                np.testing.assert_allclose((p0[a, s, j] + p1[a, s, j]) / 2, centre, atol=1e-12)
                if cap.is_sphere:
                    continue
                assert shape.lz == pytest.approx(2 * twin.model.geom_size[gid, 1])
                z_mj = twin.data.geom_xmat[gid].reshape(3, 3)[:, 2]
                w, x, y, z = quat[a, s, j]
                z_fcl = np.array(
                    [2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]
                )
                assert abs(abs(z_fcl @ z_mj) - 1.0) < 1e-12


def test_workspace_for_and_default() -> None:
    lone = grid_cell(1, iterations=2)
    assert workspace_for(lone) is None
    pair = scenario_from_text(two_arm_text((-0.6, 0.0, 0.0)))
    assert isinstance(workspace_for(pair), CollisionWorld)
    assert isinstance(CellSimulation(pair, 0).workspace, CollisionWorld)
    assert CellSimulation(pair, 0, workspace=None).workspace is None


def test_colliding_pose_is_skipped() -> None:
    pair = scenario_from_text(two_arm_text((-0.6, 0.0, 0.0)))
    sim = CellSimulation(pair, 0)
    _command(sim, [Q_ZERO, Q_ZERO])  # r0 reaches through r1's base column
    out = sim.step()
    assert list(out.skipped_collision) == [2, 2]
    assert all(len(b) == 0 for bs in out.batches for b in bs)
    assert np.all(out.clearance_m == 0.0)
    _command(sim, [Q_TURNED, Q_ZERO])  # r0 turned away: the bases are 0.6 m apart
    out = sim.step()
    assert list(out.skipped_collision) == [0, 0]
    assert [sum(len(b) for b in bs) for bs in out.batches] == [2, 2]
    assert out.clearance_m[0] == pytest.approx(0.6 - 2 * UR5.link_radii[0], abs=1e-6)


def test_collision_counted_in_cell_infos() -> None:
    cell = CalibrationCell(scenario_from_text(two_arm_text((-0.6, 0.0, 0.0))))
    cell.reset()
    _command(cell.sim, [Q_ZERO, Q_ZERO])
    cell.step(np.zeros((2, P_MAX)))
    _, _, _, _, infos = cell.step(np.zeros((2, P_MAX)))
    assert [i["skipped_collision"] for i in infos] == [2, 2]
    assert [i["delivered"] for i in infos] == [0, 0]


def test_arm_in_the_beam_loses_the_measurement() -> None:
    tracker = np.array([2.5, 0.0, 0.5])
    tracker_list = tuple(float(v) for v in tracker)
    a = ArmGeometry.mounted(UR5)
    target = chain(a, np.zeros(39), Q_REACH[None]).point[0, 0]
    mid = (target + tracker) / 2
    pair = scenario_from_text(two_arm_text((float(mid[0]), float(mid[1]), 0.0), tracker_list))
    sim = CellSimulation(pair, 0)
    _command(sim, [Q_REACH, Q_UPRIGHT])  # r1 stands upright on the sight line to r0's target
    out = sim.step()
    assert list(out.skipped_collision) == [0, 0]
    assert list(out.lost_occlusion) == [2, 0]
    assert [sum(len(b) for b in bs) for bs in out.batches] == [0, 2]
    # Folded down and away, r1 no longer blocks the same target.
    q = np.stack([np.tile(Q_REACH, (2, 1)), np.tile(Q_ZERO, (2, 1))])
    assert not sim.workspace.check(q)[2][0].any()


def _brute_force_clearance(world: CollisionWorld, q: np.ndarray) -> np.ndarray:
    """Every link pair of every arm pair through fcl.distance, no broadphase."""
    p0, p1, _, quat = world.link_poses(q)
    A, N = q.shape[:2]
    out = np.full((A, N), world.cap)
    caps = [link_capsules(g.robot) for g in world.arms]
    for n in range(N):
        objs = [
            [
                fcl.CollisionObject(
                    fcl.Sphere(c.radius) if c.is_sphere else fcl.Capsule(c.radius, c.length),
                    fcl.Transform(quat[a, n, j], (p0[a, n, j] + p1[a, n, j]) / 2),
                )
                for j, c in enumerate(caps[a])
            ]
            for a in range(A)
        ]
        for a in range(A):
            for b in range(A):
                if a == b:
                    continue
                for oa in objs[a]:
                    for ob in objs[b]:
                        d = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
                        out[a, n] = min(out[a, n], max(d, 0.0))
    return out


def test_clearance_is_the_exact_minimum_distance() -> None:
    loaded = grid_cell(5, spacing_m=1.0, iterations=2)
    world = workspace_for(loaded)
    q = np.random.default_rng(1).uniform(-2.5, 2.5, (5, 3, 6))
    _, clearance, _ = world.check(q)
    np.testing.assert_allclose(clearance, _brute_force_clearance(world, q), atol=1e-6)
    # Memoised: the same command gives the same answer without FCL.
    queries = world.stats.distance_queries
    np.testing.assert_array_equal(world.check(q)[1], clearance)
    assert world.stats.distance_queries == queries and world.stats.cache_hits == q.shape[1]


def test_memo_answers_each_slot_as_a_fresh_check_would() -> None:
    """Checks drawn from a pool of instants, repeated in new combinations: the memo answers
    every slot it has seen, and each answer is the unmemoised check's, bit for bit (arm
    contacts, an obstacle, blocked sight lines)."""
    from fleetcal.cells.scenario_schema import Obstacle

    arms = [ArmGeometry.mounted(UR5, b) for b in ((0, 0, 0), (-0.6, 0, 0), (0, 0.7, 0))]
    box = [Obstacle(center_m=(0.3, -0.4, 0.3), size_m=(0.3, 0.3, 0.6))]
    world, fresh = CollisionWorld(arms, box), CollisionWorld(arms, box, cache_entries=0)
    rng = np.random.default_rng(7)
    pool = rng.uniform(-2.5, 2.5, (24, 3, 6))
    pool[::3, 0] = Q_ZERO  # arm 0 reaches through arm 1's base column
    seen: set[int] = set()
    for _ in range(12):
        picks = rng.integers(0, len(pool), 8)
        q = np.ascontiguousarray(pool[picks].transpose(1, 0, 2))
        hits = world.stats.cache_hits
        got, want = world.check(q), fresh.check(q)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
            assert np.array_equal(np.signbit(g), np.signbit(w))
        assert world.stats.cache_hits - hits == sum(int(p) in seen for p in picks)
        seen.update(int(p) for p in picks)
    everything = fresh.check(np.ascontiguousarray(pool.transpose(1, 0, 2)))
    assert everything[0].any() and everything[2].any() and fresh.stats.poses_moved > 0
    assert world.stats.cache_hits > 0 and world.stats.poses_moved < fresh.stats.poses_moved


def test_own_links_never_count() -> None:
    far = [ArmGeometry.mounted(UR5, (0, 0, 0)), ArmGeometry.mounted(UR5, (20, 0, 0))]
    world = CollisionWorld(far)
    folded = np.array([0.0, -2.5, 2.8, -2.0, 1.5, 0.0])  # links of one arm close together
    collides, clearance, occluded = world.check(np.tile(folded, (2, 4, 1)))
    assert not collides.any() and not occluded.any()
    np.testing.assert_array_equal(clearance, world.cap)
    assert world.stats.distance_queries == 0


def test_broadphase_keeps_fcl_work_per_arm_bounded() -> None:
    """With 36 arms an all-pairs check would query 35 neighbours per arm and slot."""
    loaded = grid_cell(36, spacing_m=1.3, iterations=2)
    world = workspace_for(loaded)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (36, 8, 6))
    world.check(q)
    per_arm_slot = world.stats.distance_queries / q.shape[0] / q.shape[1]
    assert per_arm_slot < 2.0


def test_capsule_kernel_equals_fcl_distance_and_contact() -> None:
    """The compiled arm-arm path against FCL itself: capsules and spheres, apart, touching
    and overlapping, random and parallel."""
    from fleetcal.cells.capsule_kernels import segment_distance

    rng = np.random.default_rng(7)
    checked = 0
    for trial in range(400):
        radii = rng.uniform(0.02, 0.08, 2)
        ends = rng.normal(0.0, 0.3, (2, 2, 3))
        if trial % 5 == 0:
            ends[1, 1] = ends[1, 0] + (ends[0, 1] - ends[0, 0])  # parallel
        if trial % 7 == 0:
            ends[0, 1] = ends[0, 0]  # a sphere
        objs = []
        for (p, q), r in zip(ends, radii, strict=True):
            length = float(np.linalg.norm(q - p))
            if length < 1e-9:
                shape, rot = fcl.Sphere(r), np.eye(3)
            else:
                z = (q - p) / length
                x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
                x /= np.linalg.norm(x)
                shape, rot = fcl.Capsule(r, length), np.stack([x, np.cross(z, x), z], axis=1)
            objs.append(fcl.CollisionObject(shape, fcl.Transform(rot, (p + q) / 2)))
        d_fcl = fcl.distance(objs[0], objs[1], fcl.DistanceRequest(), fcl.DistanceResult())
        d = segment_distance(ends[0, 0], ends[0, 1], ends[1, 0], ends[1, 1]) - radii.sum()
        contact = fcl.collide(objs[0], objs[1], fcl.CollisionRequest(), fcl.CollisionResult())
        assert (d < 0) == bool(contact)
        if d > 0:
            checked += 1
            assert d == pytest.approx(d_fcl, abs=1e-9)
    assert checked > 200


def test_sight_lines_blocked_exactly_where_fcl_says() -> None:
    loaded = grid_cell(6, spacing_m=0.9, iterations=2)
    world = workspace_for(loaded)
    q = np.random.default_rng(3).uniform(-2.5, 2.5, (6, 16, 6))
    _, _, occluded = world.check(q)
    p0, p1, tool, quats = world.link_poses(q)
    want = np.zeros_like(occluded)
    for a in range(6):
        for n in range(16):
            others = [b for b in range(6) if b != a]
            for b in others:
                world._move(b, ((p0 + p1) / 2)[b, n], quats[b, n].tolist())
            want[a, n] = world._beam_blocked(world.tracker, tool[a, n], others)
    assert want.any() and not want.all()
    np.testing.assert_array_equal(occluded, want)


def test_an_arm_stands_on_a_table_and_can_still_hit_it() -> None:
    """A box wholly below an arm's mounting plane carries it: the base column's end cap,
    which reaches below the flange, is not a collision at every pose; the other links hit
    the table as they hit any obstacle, and an arm hung from a ceiling stands on no table."""
    from fleetcal.cells.collision_world import supporting_obstacles
    from fleetcal.cells.scenario_schema import Obstacle

    table = Obstacle(center_m=(0.0, 0.0, -0.05), size_m=(3.0, 3.0, 0.1))  # top at the base
    wall = Obstacle(center_m=(-1.2, 0.0, 0.5), size_m=(0.1, 3.0, 2.0))
    upright = ArmGeometry.mounted(UR5, (0, 0, 0))
    hung = ArmGeometry.mounted(UR5, (0, 0, 1.5), (180, 0, 0))
    world = CollisionWorld([upright], [table, wall])
    lo, hi = world.obstacle_lo, world.obstacle_hi
    assert supporting_obstacles(upright, lo, hi) == {0}
    assert supporting_obstacles(hung, lo, hi) == frozenset()
    reaching_up = np.array([np.pi, -1.2, 0.4, 0, 0, 0])
    into_table = np.array([np.pi, 0.6, 0.3, 0, 0, 0])  # shoulder down: the forearm in the top
    collides, clearance, _ = world.check(np.array([[reaching_up, into_table]]))
    assert collides.tolist() == [[False, True]], clearance
    assert world.min_clearance < clearance[0, 0] < 2.0  # measured, the column's contact left out
    assert fcl.distance(world.links[0][0], world.obstacle_objects[0]) <= 0  # which it touches
    # Against FCL's manager on the other links: the same distance, the column left out.
    world._move(0, *_centres_and_quats(world, reaching_up))
    others = fcl.DynamicAABBTreeCollisionManager()
    others.registerObjects(world.links[0][1:])
    others.setup()
    data = fcl.DistanceData()
    others.distance(world.obstacle_manager, data, fcl.defaultDistanceCallback)
    column_to_wall = fcl.distance(world.links[0][0], world.obstacle_objects[1])
    want = min(data.result.min_distance, column_to_wall)
    assert world._obstacle_distance(0) == pytest.approx(want, abs=1e-12)


def _centres_and_quats(world: CollisionWorld, q: np.ndarray) -> tuple[np.ndarray, list]:
    p0, p1, _, quats = world.link_poses(q[None, None])
    return (p0 + p1)[0, 0] / 2, quats[0, 0].tolist()
