"""Calibrator options a user writes: every kind lists only options it takes, and an option
that would do nothing in its company is refused with the option named."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.policies.options import check_options
from fleetcal.policies.registry import KINDS, make_calibrator, option_names


def test_none_takes_no_options_and_says_so():
    assert option_names("none") == []
    with pytest.raises(ValueError, match=r"valid: \[\]"):
        make_calibrator("none", {"args": [1, 2]})


def test_every_kind_lists_only_named_options():
    for kind in [*KINDS, "rl", "rl_bank"]:
        assert not {"args", "kwargs"} & set(option_names(kind)), kind


def test_robust_prior_without_a_window_is_refused():
    with pytest.raises(ConfigError) as exc:
        check_options("ekf_elastic", {"robust_prior": True})
    assert exc.value.field == "options.robust_prior" and "no window" in exc.value.message
    assert check_options("ekf_elastic", {"robust_prior": True, "window": 40}).robust_prior
    assert check_options("mhe_elastic", {"robust_prior": True}).window == 40
