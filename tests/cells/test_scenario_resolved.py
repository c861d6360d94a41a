"""The resolved scenario a run records loads again, from any folder, as the same scenario:
every shipped and suite scenario, sections written switched off, a run shortened below a
disturbance, and records written by real runs (the same traces, bit for bit)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from fleetcal.cells.scenario_catalog import scenarios_dir
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_resolved import resolved
from fleetcal.cells.scenario_schema import Scenario

SHIPPED = sorted(scenarios_dir().glob("*.yaml")) + sorted(
    (scenarios_dir() / "suite").glob("*.yaml")
)


def _json(doc: dict) -> dict:
    return json.loads(json.dumps(doc))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_the_record_of_every_shipped_scenario_loads_as_the_same_scenario(
    path: Path, tmp_path, monkeypatch
):
    sc = load_scenario(path).scenario
    doc = resolved(sc, path.parent)
    monkeypatch.chdir(tmp_path)  # the record runs from any folder
    again = load_scenario(_json(doc)).scenario
    assert resolved(again) == doc
    custom = any(r.model not in ("ur5", "irb120") for r in sc.cell.robots)
    if not custom:  # a robot file's path is written absolute: the rest is field for field
        assert again == sc
    assert doc["iterations"] == sc.iterations and "effects" in doc  # defaults filled in


def test_a_section_written_switched_off_is_kept_as_written():
    data = {
        "name": "x",
        "cell": {"robots": [{"id": "r1"}]},
        "effects": {
            "compliance": {"enabled": False},
            "hardening": {"enabled": False, "scale": 0.3},
            "thermal": {"enabled": False},
            "gradient": {"enabled": False},
        },
    }
    sc = Scenario.model_validate(data)
    assert Scenario.model_validate(_json(resolved(sc))) == sc


def _trace(res) -> list:
    return res.doc["episodes"][0]["robots"][0]["trace_mm"]


@pytest.mark.parametrize("name", ["quickstart", "joint_fault"])  # joint_fault: cut before it
def test_what_a_run_records_runs_again_to_the_same_traces(name):
    from fleetcal.api import run

    with warnings.catch_warnings():  # joint_fault warns that the run ends before its fault
        warnings.simplefilter("ignore")
        first = run(name, episodes=1, iterations=3, calibrators=["lm"])
    again = run(first.doc["scenario"], episodes=1, iterations=3, calibrators=["lm"])
    assert again.doc["scenario"] == first.doc["scenario"]
    assert _trace(again) == _trace(first)
