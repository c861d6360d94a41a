"""Tables print no bootstrap interval from too few samples: two values' percentile bootstrap
is about their range, far from a 95 % interval."""

import numpy as np

from fleetcal.cells.metrics import MIN_CI_SAMPLES, bootstrap_ci, ci_text


def test_too_few_samples_print_no_interval():
    assert ci_text(float("nan"), float("nan"), 0) == "-"
    lo, hi = bootstrap_ci(np.array([0.1, 0.3]))
    assert (lo, hi) == (0.1, 0.3)  # the range: what the table no longer calls a 95 % CI
    assert ci_text(lo, hi, 2) == "n=2: too few"
    v = np.linspace(0.1, 0.5, MIN_CI_SAMPLES)
    assert ci_text(*bootstrap_ci(v), MIN_CI_SAMPLES).startswith("[0.")
