"""Parameter counts a regression in the parameterisation would break (robots.md facts)."""

import numpy as np
import pytest

from fleetcal.cells.identifiability import identifiable_subset, observability, stacked_jacobian
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import typical_scale
from fleetcal.cells.robot import load_robot


def _poses(rb, n=60, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(np.maximum(rb.lower, -np.pi), np.minimum(rb.upper, np.pi), (n, 6))


@pytest.mark.parametrize(
    ("model", "hayati", "count"),
    [("ur5", True, 27), ("irb120", True, 27), ("ur5", False, 25), ("irb120", False, 26)],
)
def test_identifiable_count(model, hayati, count):
    rb = load_robot(model)
    assert len(identifiable_subset(ArmGeometry.mounted(rb), _poses(rb), hayati)) == count


def test_tool_point_on_flange_axis_is_less_identifiable():
    """With the point on the flange axis, joint 6 no longer moves it. This parameterisation
    (tool point in the flange frame, full SVD rank agrees) then identifies 26."""
    rb = load_robot("ur5")
    on_axis = rb.__class__(**{**rb.__dict__, "tool_point": np.array([0.0, 0.0, 0.05])})
    assert len(identifiable_subset(ArmGeometry.mounted(on_axis), _poses(rb))) == 26


def test_observability_indices_prefer_spread_poses():
    rb = load_robot("ur5")
    geom = ArmGeometry.mounted(rb)
    spread = _poses(rb, 30)
    narrow = np.full((30, 6), 0.3) + np.random.default_rng(2).normal(0, 0.02, (30, 6))
    idx = identifiable_subset(geom, spread)

    def o(q):
        J = stacked_jacobian(geom, np.zeros(39), q)[:, idx] * typical_scale()[idx]
        return observability(J)

    assert o(spread)["O1"] > o(narrow)["O1"]
    assert o(spread)["O3"] > o(narrow)["O3"]


@pytest.mark.parametrize("model", ["ur5", "irb120"])
def test_subset_does_not_depend_on_the_last_bit_of_the_poses(model):
    """Exactly dependent pairs (j1 dd / base z) are decided by the model, not by rounding:
    poses moved by 1e-13 rad keep the same subset."""
    rb = load_robot(model)
    geom = ArmGeometry.mounted(rb, (0.3, 0.1, 0.0), (0.0, 0.0, 35.0))
    rng = np.random.default_rng(5)
    for seed in range(6):
        q = _poses(rb, 24, seed)
        want = identifiable_subset(geom, q)
        assert len(want) == 27
        for _ in range(4):
            got = identifiable_subset(geom, q + rng.normal(0.0, 1e-13, q.shape))
            np.testing.assert_array_equal(got, want)
