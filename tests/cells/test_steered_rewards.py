"""The steered MDP's rewards: the excursion cost charges an update for the error it adds at the
same truth, and nothing for what it removes."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import RewardConfig
from fleetcal.cells.steered_mdp import rewards


def test_excursion_cost_charges_only_what_an_update_made_worse() -> None:
    e_prev, e_new = np.array([0.10, 0.10]), np.array([0.05, 0.40])  # better, worse
    args = (np.array([3.0, 3.0]), np.zeros((2, 5)), np.array([5, 5]), np.array([40, 40]))
    plain = rewards(RewardConfig(kind="time_weighted"), e_prev, e_new, *args)
    charged = rewards(RewardConfig(kind="time_weighted", excursion_cost=2.0), e_prev, e_new, *args)
    np.testing.assert_array_equal(charged[0], plain[0])
    np.testing.assert_allclose(plain[1] - charged[1], 2.0 * 0.30 / 3.0)
