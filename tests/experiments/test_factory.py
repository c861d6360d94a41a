"""fleet_factory pieces on plain data: settings, per-cell variation, coordinator config, the
constraint count from what the robots did."""

from pathlib import Path

import numpy as np

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.factory import coordinator_config, floor_workspaces, violations
from fleetcal.experiments.factory_floor import CALIBRATING, CellLog, FloorResult, shifted
from fleetcal.experiments.factory_settings import FactorySettings, deep_merge, load_settings
from fleetcal.fleet.overlap import overlapping_pairs

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "fleet_factory.yaml"


def test_sibling_settings_load_and_name_the_schedulers():
    s = load_settings(SCENARIO)
    assert {"periodic", "threshold", "detector"} <= set(s.schedulers)
    assert set(s.default_schedulers) <= set(s.schedulers)
    assert len(s.cells) >= 2


def test_deep_merge_keeps_siblings():
    assert deep_merge({"a": {"x": 1, "y": 2}, "b": 1}, {"a": {"y": 3}}) == {
        "a": {"x": 1, "y": 3},
        "b": 1,
    }


def test_coordinator_config_is_valid_and_sim_timed():
    from fleetcal.fleet.config import CoordinatorConfig

    s = load_settings(SCENARIO)
    ws = floor_workspaces(SCENARIO, s)
    for name in s.schedulers:
        cfg = CoordinatorConfig.model_validate(coordinator_config(s, name, ws, 300.0, len(ws)))
        assert cfg.triggers.sample_period_s == 300.0
        assert cfg.budget.fleet_size == len(ws)
        pairs = cfg.overlap_pairs()
        # the IRB 120 overlaps both UR5s of its cell; the UR5s do not meet; cells never do
        assert frozenset({"cell1-irb", "cell1-ur5_a"}) in pairs
        assert frozenset({"cell1-ur5_a", "cell1-ur5_b"}) not in pairs
        assert all(len({r.split("-")[0] for r in p}) == 1 for p in pairs)
    periodic = coordinator_config(s, "periodic", ws, 300.0, 9)["triggers"]
    assert periodic["maintenance_period_s"] and not periodic["use_limit"]


def test_shifted_moves_every_disturbance_start_with_wraparound():
    loaded = load_scenario(SCENARIO)
    starts = [d.start for d in loaded.scenario.disturbances]
    moved = shifted(loaded, -41, 306).scenario.disturbances
    assert [d.start for d in moved] == [(s - 41) % 306 for s in starts]
    assert shifted(loaded, 0, 306) is loaded


def _floor(states: dict[str, list[int]]) -> FloorResult:
    ids = list(states)
    st = np.array([states[r] for r in ids], dtype=np.int8)
    z = np.zeros(st.shape)
    cell = type("C", (), {})()
    cell.robot_ids, cell.log = ids, CellLog(ids, st, z, z, z, z)
    return FloorResult([cell], {}, 0.0, 0)


def test_violations_count_over_k_and_overlapping_pairs():
    C = CALIBRATING
    f = _floor({"c-a": [C, C, 0, 0], "c-b": [C, 0, 0, C], "c-c": [C, 0, C, C]})
    v = violations(f, k=2, pairs=[("c-a", "c-b"), ("c-b", "c-c")])
    assert v == {"over_k": 1, "overlap": 3, "total": 4}
    assert violations(f, k=3, pairs=[])["total"] == 0


def test_reach_spheres_of_the_template_cell():
    s = FactorySettings()
    ws = floor_workspaces(SCENARIO, s)
    pairs = overlapping_pairs({r: (w["base_m"], w["reach_m"]) for r, w in ws.items()})
    assert len(pairs) == 2 * len(s.cells)
