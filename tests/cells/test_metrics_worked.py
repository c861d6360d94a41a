"""Metrics against hand-worked numbers."""

import numpy as np

from fleetcal.cells.metrics import (
    bootstrap_ci,
    contraction_ratio,
    disturbance_response,
    e_rms_mm,
    episode_mean_and_variance,
    ewma,
    iso9283,
    iterations_to,
)


def test_e_rms_hand_worked():
    true = np.zeros((2, 3))
    pred = np.array([[3e-3, 4e-3, 0.0], [0.0, 0.0, 0.0]])  # 5 mm and 0 mm
    assert abs(e_rms_mm(true, pred) - np.sqrt(12.5)) < 1e-12


def test_ewma_hand_worked():
    np.testing.assert_allclose(ewma(np.array([1.0, 2.0, np.nan, 0.0])), [1.0, 1.2, 1.2, 0.96])


def test_episode_mean_variance():
    assert episode_mean_and_variance(np.array([1.0, 2.0, 3.0])) == (2.0, 2.0 / 3.0)


def test_contraction_ratio_geometric():
    trace = 4.0 * 0.5 ** np.arange(5)  # halves each step, floor at the end
    assert abs(contraction_ratio(trace) - 0.5) < 1e-12


def test_iterations_to_sub_mm():
    assert iterations_to(np.array([3.0, 1.5, 0.9, 0.5])) == 2
    assert iterations_to(np.array([3.0, 1.5])) is None


def test_recovery_after_step_disturbance():
    trace = np.array([0.2, 0.2, 0.2, 1.0, 0.6, 0.3, 0.24, 0.2])
    r = disturbance_response(trace, start=3, end=4, label="joint_fault")
    assert r.worst_mm == 1.0
    assert r.recovery_iterations == 3  # index 6 is the first back under 0.25


def test_iso9283_hand_worked():
    commanded = np.zeros((1, 3))
    attained = np.array([[[1e-3, 0, 0]], [[3e-3, 0, 0]]])  # mean at 2 mm, spread +-1 mm
    ap, rp = iso9283(attained, commanded)
    assert abs(ap[0] - 2.0) < 1e-12
    assert abs(rp[0] - (1.0 + 3 * 0.0)) < 1e-12


def test_bootstrap_interval_contains_mean():
    v = np.random.default_rng(0).normal(1.0, 0.1, 50)
    lo, hi = bootstrap_ci(v)
    assert lo < v.mean() < hi and hi - lo < 0.1
