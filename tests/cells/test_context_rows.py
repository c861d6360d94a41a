"""The context columns' kernel gives numpy's formulas bitwise (inf, NaN and the cap exactly,
more deliveries than poses), and the actions' finiteness check sees every NaN and inf."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.iteration_context import CLEARANCE_CAP_M
from fleetcal.cells.mdp_kernels import all_finite, context_rows


def test_context_rows_are_the_numpy_formulas() -> None:
    rng = np.random.default_rng(5)
    delivered = np.array([0, 3, 8, 9, 8, 1, 5])
    payload = rng.uniform(0.0, 6.0, 7)
    rated = np.maximum(rng.uniform(0.0, 5.0, 7), 1e-6)
    clearance = np.array([np.inf, np.nan, CLEARANCE_CAP_M, -0.0, 0.37, 5.0, -np.inf])
    lost, fraction, capped = context_rows(delivered, 8, payload, rated, clearance, 2.0)
    assert lost.tobytes() == (1.0 - np.minimum(delivered, 8) / 8).tobytes()
    assert fraction.tobytes() == (payload / rated).tobytes()
    assert capped.tobytes() == np.fmin(clearance, CLEARANCE_CAP_M).tobytes()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_all_finite_sees_every_non_finite_value(bad: float) -> None:
    a = np.zeros((3, 39))
    assert all_finite(a)
    a[2, 38] = bad
    assert not all_finite(a)
    assert not all_finite(np.asfortranarray(a))
