"""Suite scores, the oracle's choice and the paired ratios, on plain numbers."""

import numpy as np
import pytest

from fleetcal.experiments.suite_metrics import (
    first_convergence,
    paired_ratio,
    pick_oracle,
    score_episode,
)


def test_oracle_picks_the_lowest_mean_e_t():
    e_t = {"lm": [0.3, 0.5], "lm[window 5]": [0.2, 0.25], "ekf": [0.1, 0.6]}
    assert pick_oracle(e_t) == "lm[window 5]"  # ekf has the lowest single seed, not mean
    assert pick_oracle({"a": [0.2], "b": [0.2]}) == "a"  # ties: first listed
    assert pick_oracle({"diverged": [np.nan, 0.01], "b": [0.4, 0.4]}) == "b"
    with pytest.raises(ValueError):
        pick_oracle({"x": [np.nan]})


def test_scores_of_a_fault_trace():
    # converges, a step fault at disturbance iteration 4 (trace index 5), back after 2 updates
    t = np.array([[3.0, 0.9, 0.22, 0.2, 0.21, 0.8, 0.5, 0.23, 0.2, 0.2]])
    d = {"type": "joint_fault", "start": 4, "duration": 0, "robots": "all"}
    s = score_episode(t, ["r0"], d, first_disturbance_start=4)
    assert s.final_mm == pytest.approx(0.2)
    assert s.e_t_mm == pytest.approx(np.mean(t[0, 1:]))
    # the initial transient (0.9 mm, under 1 mm) is not "converged": 0.9 > 1.2 x 0.2
    assert first_convergence(t[0], 5) == 2
    assert s.worst_after_convergence_mm == pytest.approx(0.8)
    # pre level = trace[4] = 0.21; back under 0.26 at trace index 7, two updates after index 5
    assert s.recovery_iterations == 2 and s.recovered == 1.0


def test_never_recovering_counts_the_iterations_left():
    t = np.array([[3.0, 0.2, 0.2, 0.9, 0.9, 0.9]])
    d = {"type": "joint_fault", "start": 2, "duration": 0, "robots": "all"}
    s = score_episode(t, ["r0"], d, 2)
    assert s.recovered == 0.0
    assert s.recovery_iterations == 3  # trace indices 3, 4, 5 left from the fault


def test_cell_scores_pair_one_sample_per_episode():
    t = np.array([[3.0, 0.4, 0.3], [2.0, 0.2, 0.1]])
    d = {"type": "burst", "start": 0, "duration": 1, "robots": ["b"]}
    s = score_episode(t, ["a", "b"], d, 0)
    assert s.final_mm == pytest.approx(0.2)
    assert s.e_t_mm == pytest.approx(0.25)
    assert s.worst_after_convergence_mm == pytest.approx(0.4)  # max over the arms
    assert s.recovery_iterations is not None  # only arm b is scored
    never = score_episode(np.array([[3.0, 2.0, 1.5]]), ["a"], None)
    assert np.isnan(never.worst_after_convergence_mm) and never.converged == 0.0
    assert never.recovery_iterations is None


def test_paired_ratio_is_the_ratio_of_means_with_a_ci_around_it():
    num = [1.0, 2.0, 3.0, None]
    den = [2.0, 2.0, 2.0, 5.0]
    r = paired_ratio(num, den)
    assert r["n"] == 3  # the seed without a value on both sides is left out
    assert r["ratio"] == pytest.approx(2.0 / 2.0)
    lo, hi = r["ci95"]
    assert lo <= r["ratio"] <= hi and lo < hi
    assert paired_ratio([1.0], [0.0])["ratio"] is None
