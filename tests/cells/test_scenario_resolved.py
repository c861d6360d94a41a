"""The resolved scenario a run records loads again as the same scenario: every shipped and
suite scenario, and a record written by a real run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fleetcal.cells.scenario_catalog import scenarios_dir
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_resolved import resolved
from fleetcal.cells.scenario_schema import Scenario

SHIPPED = sorted(scenarios_dir().glob("*.yaml")) + sorted(
    (scenarios_dir() / "suite").glob("*.yaml")
)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_record_of_every_shipped_scenario_loads_as_the_same_scenario(path: Path):
    sc = load_scenario(path).scenario
    doc = resolved(sc)
    assert Scenario.model_validate(json.loads(json.dumps(doc))) == sc
    assert doc["iterations"] == sc.iterations and "effects" in doc  # defaults filled in


def test_what_a_run_records_runs_again(tmp_path):
    from fleetcal.api import run

    first = run("quickstart", episodes=1, iterations=2, calibrators=["lm"])
    again = run(first.doc["scenario"], episodes=1, iterations=2, calibrators=["lm"])
    assert again.doc["scenario"] == first.doc["scenario"]
    assert (
        again.doc["episodes"][0]["robots"][0]["trace_mm"]
        == first.doc["episodes"][0]["robots"][0]["trace_mm"]
    )
