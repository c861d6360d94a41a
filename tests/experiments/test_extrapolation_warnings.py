"""An arm whose extrapolation shell holds no reachable pose is warned of before the run."""

from __future__ import annotations

import pytest

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.extrapolation_warnings import missing_extrapolation_warnings


def _sim(size_m: float, extrapolation_count: int = 30) -> CellSimulation:
    region = {"center_m": [0.4, 0.0, 0.3], "size_m": [size_m] * 3}
    return CellSimulation(
        load_scenario(
            {
                "name": "small_region",
                "seed": 1,
                "episodes": 1,
                "iterations": 3,
                "cell": {"robots": [{"id": "r0", "model": "ur5"}]},
                "poses": {"program": "static", "count": 4, "per_iteration": 4, "region": region},
                "validation": {"count": 4, "extrapolation_count": extrapolation_count},
                "calibrators": [{"name": "lm", "kind": "lm"}],
            }
        ),
        0,
    )


def test_a_region_too_small_for_extrapolation_poses_is_warned_of():
    sim = _sim(0.08)
    assert [len(q) for q in sim.extrapolation_q] == [0]
    (line,) = missing_extrapolation_warnings(sim)
    assert line.startswith("robot 'r0': none of the 30 extrapolation poses fits")
    assert "validation.extrapolation_scale" in line


@pytest.mark.parametrize(("size_m", "count"), [(0.3, 30), (0.08, 0)])
def test_no_warning_where_the_poses_exist_or_none_were_asked_for(size_m, count):
    assert missing_extrapolation_warnings(_sim(size_m, count)) == []


def test_every_shipped_scenario_has_its_extrapolation_poses():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "scenarios"
    files = [f for f in sorted(root.rglob("*.yaml")) if "robots" not in f.parts]
    assert len(files) > 20
    for f in files:
        assert missing_extrapolation_warnings(CellSimulation(load_scenario(f), 0)) == [], f
