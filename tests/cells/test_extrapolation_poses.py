"""Extrapolation poses from the per-arm outside-the-region mask are the poses a fresh FK of
each episode's candidates keeps, bit for bit."""

from __future__ import annotations

import numpy as np

from fleetcal.cells import extrapolation_poses as ex
from fleetcal.cells.cell_parts import arm_region
from fleetcal.cells.poses import sample_indices_in_region
from fleetcal.cells.scenario_loader import load_scenario


def _fresh(geom, region, spec, rng) -> np.ndarray:
    """The definition: FK of this episode's candidates, keep those outside."""
    n = spec.extrapolation_count
    for factor in (4, 16):
        library, idx = sample_indices_in_region(
            geom, region, factor * n, rng, spec.extrapolation_scale
        )
        q = library[idx]
        outside = q[ex.outside_region(geom, region, q)]
        if len(outside) >= n:
            return outside[:n]
    return np.zeros((0, 6))


def test_cached_mask_keeps_the_poses_a_fresh_fk_keeps() -> None:
    loaded = load_scenario("scenarios/multi_robot_cell.yaml")
    spec = loaded.scenario.validation
    ex.clear()
    for episode in range(3):
        for i, geom in enumerate(loaded.arms):
            region = arm_region(loaded, i)
            want = _fresh(geom, region, spec, np.random.default_rng([episode, i]))
            got = ex.extrapolation_poses(geom, region, spec, np.random.default_rng([episode, i]))
            assert len(got) == spec.extrapolation_count
            assert got.tobytes() == want.tobytes()


def test_library_fk_is_the_same_in_any_batch() -> None:
    loaded = load_scenario("scenarios/multi_robot_cell.yaml")
    geom, region = loaded.arms[1], arm_region(loaded, 1)
    library, _ = sample_indices_in_region(geom, region, 10, np.random.default_rng(0), 1.5)
    full = ex.outside_region(geom, region, library)
    rng = np.random.default_rng(1)
    for n in (1, 3, 8, 120, 480):
        idx = rng.choice(len(library), n, replace=False)
        assert np.array_equal(ex.outside_region(geom, region, library[idx]), full[idx])
