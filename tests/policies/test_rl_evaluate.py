"""`fleetcal train` / `fleetcal evaluate` wiring and the paired evaluation table."""

from __future__ import annotations

import argparse

from fleetcal.cli import evaluate as evaluate_cli
from fleetcal.cli import train as train_cli
from fleetcal.experiments.evaluation import evaluate, format_table

SCENARIO = """
name: rl_eval_tiny
seed: 5
episodes: 2
iterations: 5
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, per_iteration: 8, count: 16}
validation: {count: 5, iso_cycles: 2}
calibrators:
  - {name: none, kind: none}
  - {name: iterative_jacobian, kind: iterative_jacobian}
"""


def test_register_adds_train_and_evaluate():
    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="command")
    train_cli.register(sub)
    evaluate_cli.register(sub)
    a = p.parse_args(["train", "--iterations", "3", "--log-dir", "runs/x", "--resume", "m.pt"])
    assert a.iterations == 3 and str(a.resume) == "m.pt" and callable(a.func)
    e = p.parse_args(["evaluate", "--scenario", "s.yaml", "--episodes", "4"])
    assert e.episodes == 4 and e.checkpoint is None and callable(e.func)


def test_evaluate_is_paired_and_adds_rl(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO)
    report = evaluate(path, episodes=2)
    res = report["results"]
    assert list(res) == ["none", "iterative_jacobian", "rl"]
    for name in res:
        assert res[name]["r0"]["episode"] == [0, 1]
    # Paired: the same worlds, so the uncalibrated error is each episode's initial error.
    assert res["rl"]["r0"]["final"][0] < res["none"]["r0"]["final"][0]
    table = format_table(report)
    assert "rl" in table and "vs rl" in table
    # rows name the robot as `fleetcal run` does: the model of a cell's only arm of it
    assert report["models"] == {"r0": "ur5"}
    assert table.splitlines()[2].split()[:2] == ["none", "ur5"]


def test_the_scenarios_own_rl_rows_are_kept_unless_a_checkpoint_replaces_them():
    from pathlib import Path

    from fleetcal.cells.scenario_schema import CalibratorEntry
    from fleetcal.experiments.evaluation import (
        calibrator_entries,
        reference_row,
        replaced_rl_rows,
    )

    mine = CalibratorEntry(name="mine", kind="rl", options={"checkpoint": "mypol.pt"})
    mf = CalibratorEntry(name="mf", kind="mhe_fading")
    kept = calibrator_entries([mine, mf], None)
    assert kept == [mine, mf] and reference_row(kept) == "mine"
    assert replaced_rl_rows([mine, mf], None) == []
    other = calibrator_entries([mine, mf], Path("other.pt"))
    assert [(c.name, c.options) for c in other] == [
        ("mf", {}),
        ("rl", {"checkpoint": "other.pt"}),
    ]
    assert replaced_rl_rows([mine, mf], Path("other.pt")) == ["mine"]
    shipped = calibrator_entries([mf], None)  # no rl row: the shipped policy's is added
    assert [(c.name, c.options) for c in shipped] == [("mf", {}), ("rl", {})]


def test_the_table_compares_against_the_reference_row():
    report = {
        "scenario": "s",
        "episodes": 2,
        "skipped": [],
        "reference": "mine",
        "results": {
            "mf": {"r0": {"final": [0.3, 0.5], "sub_mm": [3, 4], "ms": [1.0]}},
            "mine": {"r0": {"final": [0.2, 0.2], "sub_mm": [2, 2], "ms": [2.0]}},
        },
    }
    table = format_table(report)
    assert "vs mine mm" in table and "+0.200" in table
    assert "> 0 means mine is better" in table


def test_the_table_labels_arms_of_one_model_by_id_and_model():
    one = {"final": [0.3, 0.5], "sub_mm": [3, 4], "ms": [1.0]}
    report = {
        "scenario": "s",
        "episodes": 2,
        "skipped": [],
        "reference": "rl",
        "results": {"rl": {"a": one, "b": one, "c": one}},
        "models": {"a": "ur5", "b": "ur5", "c": "irb120"},
    }
    rows = [line.split()[1:3] for line in format_table(report).splitlines()[2:5]]
    assert rows == [["a", "(ur5)"], ["b", "(ur5)"], ["irb120", "0.400"]]
    del report["models"]  # a report written before the models were recorded: the ids
    assert format_table(report).splitlines()[2].split()[1] == "a"


def test_a_robot_file_is_labelled_by_its_robots_name(tmp_path):
    """A custom arm's row reads its robot's name, as `fleetcal run` labels it, not the path
    the scenario gives its file."""
    from pathlib import Path

    shipped = Path(__file__).resolve().parents[2] / "scenarios" / "custom_robot.yaml"
    report = evaluate(shipped, episodes=1)
    (model,) = set(report["models"].values())
    assert not model.endswith(".yaml") and "/" not in model
    assert model in format_table(report).splitlines()[2]
