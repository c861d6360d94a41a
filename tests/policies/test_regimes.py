"""Training regimes: valid scenarios, drawn per episode, covering the ranges issue 11 names,
built-in robots only (robot files stay out of training to measure transfer)."""

from __future__ import annotations

import pytest
import yaml

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.policies.regimes import RATED_KG, RegimeRanges, random_regime, regime_dict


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


def test_a_regime_written_as_a_scenario_file_loads_the_same(tmp_path):
    """Training validates the regime's dict directly; as a YAML file it is the same scenario,
    so any training regime can be saved and run with `fleetcal run`."""
    for n_arms, episode in ((1, 3), (4, 17)):
        path = tmp_path / f"regime_{episode}.yaml"
        path.write_text(yaml.safe_dump(regime_dict(n_arms, episode), sort_keys=False))
        from_file = load_scenario(path)
        direct = random_regime(n_arms, episode)
        assert from_file.scenario.model_dump() == direct.scenario.model_dump()
        assert [a.name for a in from_file.robots] == [a.name for a in direct.robots]


def test_production_paths_add_draws_only_after_every_other_one():
    """Turned on, a trajectory world gets a short cycle carrying a part; everything else the
    episode draws is what it draws with them off (the RL policy's worlds are unchanged)."""
    on = RegimeRanges(p_production_path=1.0)
    seen = 0
    for ep in range(80):
        base, prod = regime_dict(2, ep), regime_dict(2, ep, on)
        assert "cycle_payload_kg" not in base["poses"]
        if base["poses"]["program"] != "trajectory":
            assert prod == base
            continue
        seen += 1
        poses = prod.pop("poses")
        assert {k: v for k, v in base.items() if k != "poses"} == prod
        assert on.trajectory_cycle[0] <= poses["count"] <= on.trajectory_cycle[1]
        lightest = min(RATED_KG[rb["model"]] for rb in base["cell"]["robots"])
        assert 0.0 <= poses["cycle_payload_kg"] <= 0.6 * lightest
        assert poses["per_iteration"] == base["poses"]["per_iteration"]
    assert seen >= 5
    random_regime(
        2, next(e for e in range(80) if regime_dict(2, e)["poses"]["program"] == "trajectory"), on
    )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"horizon": 5}, "horizon expected a \\[low, high\\] pair, got 5"),
        ({"thermal_K": [12.0, 2.0]}, "thermal_K expected a \\[low, high\\] pair"),
        ({"programs": ["grid", 3]}, "programs expected a non-empty list of strings"),
        ({"p_thermal": "often"}, "p_thermal expected a number"),
        ({"validation_count": 2.5}, "validation_count expected an integer"),
    ],
)
def test_range_overrides_of_the_wrong_shape_are_errors(override, message):
    with pytest.raises(ValueError, match=message):
        RegimeRanges.from_dict(override)


def test_range_overrides_of_the_right_shape_apply():
    r = RegimeRanges.from_dict({"periods_s": [60, 300], "p_thermal": 1, "horizon": [5, 6]})
    assert r.periods_s == (60, 300) and r.p_thermal == 1 and r.horizon == (5, 6)


def test_few_static_points_change_only_a_static_world_s_poses():
    """Turned on, a static world measures a few fixed points, every one at every iteration
    (as the suite's static_point scenarios do); every other draw is as with it off."""
    on = RegimeRanges(p_few_static=1.0)
    seen = 0
    for ep in range(80):
        base, few = regime_dict(2, ep), regime_dict(2, ep, on)
        if base["poses"]["program"] != "static":
            assert few == base
            continue
        seen += 1
        poses = few.pop("poses")
        assert {k: v for k, v in base.items() if k != "poses"} == few
        assert on.few_static_count[0] <= poses["count"] <= on.few_static_count[1]
        assert poses["per_iteration"] == poses["count"] and poses["program"] == "static"
    assert seen >= 5
    random_regime(
        2, next(e for e in range(80) if regime_dict(2, e)["poses"]["program"] == "static"), on
    )
