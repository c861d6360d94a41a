"""LastPoint remembers the last point's value by the point's bytes, not its identity."""

from __future__ import annotations

import numpy as np

from fleetcal.policies.last_point import LastPoint


def test_the_same_values_are_computed_once_and_a_new_point_again() -> None:
    calls: list[float] = []

    def compute(z: np.ndarray) -> float:
        calls.append(float(z.sum()))
        return float(z.sum())

    at = LastPoint(compute)
    z = np.array([1.0, 2.0])
    assert at(z) == 3.0 and at(z.copy()) == 3.0  # a copy of the point is the same point
    assert at(np.array([1.0, 2.5])) == 3.5
    assert at(z) == 3.0  # one entry: the first point is computed again
    assert calls == [3.0, 3.5, 3.0]
