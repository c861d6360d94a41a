"""Training regimes: valid scenarios, drawn per episode, covering the ranges issue 11 names,
built-in robots only (robot files stay out of training to measure transfer)."""

from __future__ import annotations

import pytest

from fleetcal.policies.regimes import RegimeRanges, random_regime, regime_dict


def test_regimes_are_reproducible_and_differ_between_episodes():
    assert regime_dict(2, 5) == regime_dict(2, 5)
    assert regime_dict(2, 5) != regime_dict(2, 6)


def test_regimes_cover_the_ranges():
    r = RegimeRanges()
    faults, per_it, programs, types, models = [], set(), set(), set(), set()
    for ep in range(300):
        d = regime_dict(1 + ep % 4, ep)
        assert len(d["cell"]["robots"]) == 1 + ep % 4
        models |= {rb["model"] for rb in d["cell"]["robots"]}
        per_it.add(d["poses"]["per_iteration"])
        programs.add(d["poses"]["program"])
        assert r.horizon[0] <= d["iterations"] <= r.horizon[1]
        for dist in d["disturbances"]:
            types.add(dist["type"])
            if dist["type"] == "joint_fault":
                faults.append(abs(dist["offset_deg"]))
    assert models == {"ur5", "irb120"}
    assert per_it == set(range(2, 9))
    assert programs == {"grid", "static", "trajectory"}
    assert {"joint_fault", "thermal_ramp", "payload_change", "burst", "sensor_dropout"} <= types
    assert min(faults) >= 0.02 and max(faults) <= 0.3 and max(faults) > 0.2


def test_random_regime_loads_as_a_scenario():
    loaded = random_regime(3, 42)
    assert len(loaded.arms) == 3
    assert all(rb.name in ("ur5", "irb120") for rb in loaded.robots)


def test_unknown_range_key_is_an_error():
    with pytest.raises(ValueError, match="horizn"):
        RegimeRanges.from_dict({"horizn": [1, 2]})
