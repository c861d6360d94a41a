"""Pose programs pick from per-arm-type libraries: the picks are valid for any mount, an
episode's picks are reproducible from its seed, and a rebuilt library is the cached one."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import pose_library
from fleetcal.cells.kinematics import ArmGeometry, chain
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.pose_library import FLOOR_MARGIN_M, POOL
from fleetcal.cells.poses import (
    UnreachableRegionError,
    _lattice,
    default_region,
    iso_cube_targets,
    reach_targets,
    sample_in_region,
)
from fleetcal.cells.robot import load_robot
from fleetcal.cells.scenario_schema import Region

MOUNTS = [((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((1.6, -0.4, 0.2), (0.0, 0.0, 135.0)),
          ((0.5, 0.5, 1.0), (180.0, 0.0, 30.0))]  # fmt: skip


def _in_region(geom: ArmGeometry, region: Region, q: np.ndarray, scale: float = 1.0) -> bool:
    c = chain(geom, np.zeros(N_PARAMS), q)
    local = (c.point[0] - geom.base_position) @ geom.base_rotation - np.asarray(region.center_m)
    inside = np.all(np.abs(local) <= np.asarray(region.size_m) * scale / 2, axis=1)
    heights = (c.origins[0] - geom.base_position) @ geom.base_rotation[:, 2]
    return bool(np.all(inside & np.all(heights[:, 2:] > -FLOOR_MARGIN_M, axis=1)))


@pytest.mark.parametrize("model", ["ur5", "irb120"])
@pytest.mark.parametrize(("position", "rpy"), MOUNTS)
def test_picks_lie_in_the_region_whatever_the_mount(model, position, rpy) -> None:
    geom = ArmGeometry.mounted(load_robot(model), position, rpy)
    region = default_region(geom.robot)
    rng = np.random.default_rng(2)
    for n, scale in ((20, 1.0), (200, 1.2)):
        q = sample_in_region(geom, region, n, rng, scale)
        assert q.shape == (n, 6) and len(np.unique(q, axis=0)) == n
        assert _in_region(geom, region, q, scale)
    targets = _lattice(np.asarray(region.center_m), np.asarray(region.size_m), 27)
    q = reach_targets(geom, targets, region, rng, min_reached=20)
    world = geom.base_position + targets @ geom.base_rotation.T
    reached = chain(geom, np.zeros(N_PARAMS), q).point[0]
    hit = np.linalg.norm(reached[:, None] - world[None], axis=2).min(axis=1)
    assert len(q) >= 20 and np.all(hit < 1e-5)
    iso = iso_cube_targets(geom, region)
    q_iso = reach_targets(geom, iso, region, rng)
    world_iso = geom.base_position + iso @ geom.base_rotation.T
    np.testing.assert_allclose(
        chain(geom, np.zeros(N_PARAMS), q_iso).point[0], world_iso, atol=1e-5
    )


def test_episodes_pick_different_poses_from_one_library() -> None:
    geom = ArmGeometry.mounted(load_robot("ur5"))
    region = default_region(geom.robot)
    a = sample_in_region(geom, region, 30, np.random.default_rng(1))
    b = sample_in_region(geom, region, 30, np.random.default_rng(2))
    again = sample_in_region(geom, region, 30, np.random.default_rng(1))
    assert again.tobytes() == a.tobytes()
    assert len({r.tobytes() for r in a} & {r.tobytes() for r in b}) < 5
    targets = _lattice(np.asarray(region.center_m), np.asarray(region.size_m), 27)
    qa = reach_targets(geom, targets, region, np.random.default_rng(1), 20)
    qb = reach_targets(geom, targets, region, np.random.default_rng(2), 20)
    assert len(qa) == len(qb) and np.mean(np.any(np.abs(qa - qb) > 1e-3, axis=1)) > 0.5


def test_a_rebuilt_library_is_the_cached_one_bitwise() -> None:
    rb = load_robot("irb120")
    region = default_region(rb)
    targets = iso_cube_targets(ArmGeometry.mounted(rb), region)
    cached = pose_library.region_pool(rb, region, 1.2).first(POOL + 10).copy()
    sol, counts = pose_library.target_solutions(rb, region, targets)
    pose_library.clear()
    fresh = pose_library.region_pool(rb, region, 1.2)
    assert fresh.first(10).tobytes() == cached[:10].tobytes()  # grown in two steps
    assert fresh.first(POOL + 10).tobytes() == cached.tobytes()
    sol2, counts2 = pose_library.target_solutions(rb, region, targets)
    assert sol2.tobytes() == sol.tobytes() and counts2.tobytes() == counts.tobytes()


def test_unreachable_region_still_raises() -> None:
    geom = ArmGeometry.mounted(load_robot("ur5"))
    far = Region(center_m=(5.0, 0.0, 0.0), size_m=(0.1, 0.1, 0.1))
    with pytest.raises(UnreachableRegionError, match="reach the region"):
        sample_in_region(geom, far, 3, np.random.default_rng(0))
    with pytest.raises(UnreachableRegionError, match="out of reach"):
        reach_targets(geom, np.array([[5.0, 0.0, 0.0]]), default_region(geom.robot),
                      np.random.default_rng(0))  # fmt: skip
