"""Tracker noise grows with distance, radial is tighter than transverse, dropouts happen."""

import numpy as np

from fleetcal.cells.tracker import DelayLine, TrackerModel, TrackerSpec


def test_noise_statistics_along_and_across_the_beam():
    tr = TrackerModel(TrackerSpec(position=(0, 0, 0), outlier_rate=0.0))
    near = np.tile([[2.5, 0.0, 0.0]], (20000, 1))
    far = np.tile([[6.5, 0.0, 0.0]], (20000, 1))
    rng = np.random.default_rng(0)
    e_near = tr.measure(near, rng).points - near
    e_far = tr.measure(far, rng).points - far
    assert abs(e_near[:, 0].std() - 5e-6) < 0.3e-6  # radial along x
    assert abs(e_near[:, 1:].std() - 10e-6) < 0.5e-6
    assert abs(e_far[:, 0].std() - (5e-6 + 4 * 6e-6)) < 1e-6


def test_dropout_and_outliers():
    tr = TrackerModel(TrackerSpec(outlier_rate=0.1, dropout_rate=0.3))
    pts = np.zeros((50000, 3))
    r = tr.measure(pts, np.random.default_rng(1))
    assert abs((~r.valid).mean() - 0.3) < 0.01
    gross = np.linalg.norm(r.points - pts, axis=1) > 0.4e-3
    assert abs(gross.mean() - 0.1) < 0.01


def test_delay_line_orders_by_due_time():
    d = DelayLine()
    d.push(0, 2, "a")
    d.push(1, 0, "b")
    assert d.pop_ready(1) == ["b"]
    assert d.pop_ready(2) == ["a"]
