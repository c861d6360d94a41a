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
