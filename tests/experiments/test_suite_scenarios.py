"""The regime suite's scenario files: every regime is there, each says what it tests, each
loads and runs one short episode, and the suite's seeds were never used in training."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.suite import MAX_SEEDS, SUITE_EPISODE_OFFSET, suite_episode

SUITE = Path(__file__).resolve().parents[2] / "scenarios" / "suite"
FILES = sorted(SUITE.glob("*.yaml"))


def test_every_regime_is_in_the_suite():
    names = {p.stem for p in FILES}
    for regime in (
        "static_point",
        "workspace_grid",
        "dynamic_trajectory",
        "burst",
        "joint_fault",
        "component_wear",
        "thermal_ramp",
        "payload_change",
        "sensor_dropout",
        "sparse",
    ):
        assert any(n.startswith(regime) for n in names), regime
    for both in (
        "static_point",
        "workspace_grid",
        "burst",
        "joint_fault",
        "component_wear",
        "thermal_ramp",
        "payload_change",
        "sparse",
    ):
        assert {f"{both}_ur5", f"{both}_irb120"} <= names
    cells = [p for p in FILES if len(load_scenario(p).robot_ids) > 1]
    assert cells, "a multi-arm cell"
    for p in cells:
        sc = load_scenario(p).scenario
        assert any(d.robots == "all" for d in sc.disturbances), f"{p.stem}: a shared disturbance"


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_suite_scenario_says_what_it_tests_and_runs(path):
    text = path.read_text()
    assert text.startswith("# Tests "), "first line: a comment saying what it tests"
    sc = load_scenario(path)
    assert sc.scenario.tags == yaml.safe_load(text).get("tags", [])
    short = with_overrides(sc, iterations=3)
    res = run_episode(short, CalibratorEntry(name="ekf", kind="ekf"), suite_episode(0))
    assert res.trace_mm.shape == (len(sc.robot_ids), 4)
    assert np.all(np.isfinite(res.trace_mm))
    assert np.all(res.trace_mm[:, -1] < res.trace_mm[:, 0])  # three updates already help


def test_suite_seeds_never_overlap_training_worlds():
    """Training episode numbers are episode_offset + seed * SEED_STRIDE + n (n >= 0, seed >= 0)."""
    from fleetcal.policies.training import load_train_config

    train_min = int(load_train_config()["training"]["episode_offset"])
    assert train_min >= SUITE_EPISODE_OFFSET + MAX_SEEDS
    assert suite_episode(0) == SUITE_EPISODE_OFFSET
    with pytest.raises(ValueError):
        suite_episode(MAX_SEEDS)
