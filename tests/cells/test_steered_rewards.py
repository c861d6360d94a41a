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


def test_a_paired_baseline_subtracts_the_unsteered_filters_reward() -> None:
    e_prev, e_new = np.array([0.10, 0.10]), np.array([0.05, 0.40])
    base = (np.array([0.10, 0.10]), np.array([0.08, 0.20]))
    args = (np.array([3.0, 3.0]), np.zeros((2, 5)), np.array([5, 5]), np.array([40, 40]))
    cfg = RewardConfig(kind="time_weighted", paired_baseline=True)
    paired = rewards(cfg, e_prev, e_new, *args, base)
    np.testing.assert_allclose(paired, (base[1] - e_new) / 3.0 / 40)


def test_in_the_env_the_baseline_is_the_filter_at_zero_action() -> None:
    """The training env's paired baseline runs the unsteered filter on the same batches: at
    zero action the two are the same filter, so every reward is exactly zero; a non-zero
    action earns what it gains over that filter."""
    from fleetcal.cells.scenario_loader import scenario_from_text
    from fleetcal.cells.steered_cell import SteeredCells
    from fleetcal.cells.steered_ekf import ESTIMATORS
    from fleetcal.policies.regimes import FixedWorld

    loaded = scenario_from_text(
        """
name: paired
seed: 3
iterations: 6
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.5, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.5, 0.0]}}
poses: {program: grid, per_iteration: 6, count: 27}
validation: {count: 6}
disturbances:
  - {type: joint_fault, start: 2, joint: 2, offset_deg: 0.1}
"""
    )
    tuning, elastic = ESTIMATORS["mhe_fading"]
    cfg = RewardConfig(kind="time_weighted", action_cost=0.0, paired_baseline=True)

    def env() -> SteeredCells:
        return SteeredCells(FixedWorld(loaded), [2], 7, reward=cfg, tuning=tuning, elastic=elastic)

    zero, steered = env(), env()
    gained = []
    for k in range(8):  # past the episode's end: the baseline is reset with the filter
        _, r0, _, _ = zero.step(np.zeros((2, 5)))
        assert np.all(r0 == 0.0), (k, r0)
        _, r1, _, _ = steered.step(np.full((2, 5), 0.3))
        gained.append(r1)
    assert np.any(np.concatenate(gained) != 0.0)
    assert np.all(np.isfinite(np.concatenate(gained)))
