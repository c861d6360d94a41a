"""Branched forget costs: a fork is an exact snapshot (its base branch is the parent's own
future), branches differ only by their first forget, and costs stop at the episode's end."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.policies import forget_branching as fb
from fleetcal.policies.forget_imitation import FORGET_ACTION, action_for
from fleetcal.policies.policy_checkpoint import load_actor
from fleetcal.policies.regimes import RegimeRanges, RegimeWorld
from fleetcal.policies.training import load_train_config, train


def test_episode_mean_stops_at_the_first_episode_end() -> None:
    err = np.array([[1.0, 4.0], [3.0, 6.0], [50.0, 8.0]])  # H=3, R=2
    done = np.array([[False, False], [True, False], [False, False]])
    assert fb.episode_mean(err, done).tolist() == [2.0, 6.0]


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match=r"training\.branching: unknown key"):
        fb.BranchConfig.from_dict({"horizn": 3})
    with pytest.raises(ValueError, match=r"training\.branching\.forgets"):
        fb.BranchConfig.from_dict({"forgets": [0.5]})
    with pytest.raises(ValueError, match=r"training\.branching\.every"):
        fb.BranchConfig.from_dict({"every": 0})


def _cells() -> SteeredCells:
    ranges = RegimeRanges(horizon=(6, 8), validation_count=5, p_fault=1.0)
    tuning, elastic = ESTIMATORS["mhe_fading"]
    return SteeredCells(RegimeWorld([1, 2], ranges), [1, 2], 4242, tuning=tuning, elastic=elastic)


def _zero(obs: np.ndarray) -> np.ndarray:
    return np.zeros((obs.shape[0], 5))


def test_a_fork_is_a_snapshot_its_base_branch_is_the_parents_future() -> None:
    cells = _cells()
    for _ in range(2):
        cells.step(_zero(cells.obs))
    zero = _zero(cells.obs)
    more = zero.copy()
    more[:, FORGET_ACTION] = action_for(0.8, 0.15)
    costs = fb.branch_costs(cells, _zero, [zero, more, zero], horizon=3, workers=2)
    assert np.array_equal(costs[0], costs[2])  # common random numbers: same branch, same cost
    assert not np.allclose(costs[0], costs[1])  # the first forget matters
    err, done = fb.branch_errors(cells, _zero, zero, 3)  # the parent lives the base branch
    assert np.array_equal(fb.episode_mean(err, done), costs[0])


def test_a_held_branch_keeps_its_forget_after_the_first_update() -> None:
    cells = _cells()
    more = _zero(cells.obs)
    more[:, FORGET_ACTION] = action_for(0.8, 0.15)
    once, held = (
        fb.branch_costs(cells, _zero, [more], horizon=3, workers=1, hold=h)[0]
        for h in (False, True)
    )
    first_once = fb.branch_costs(cells, _zero, [more], horizon=1, workers=1)[0]
    first_held = fb.branch_costs(cells, _zero, [more], horizon=1, workers=1, hold=True)[0]
    assert np.array_equal(first_once, first_held)  # the same first update
    assert not np.allclose(once, held)  # then the held forget goes on forgetting


def test_collected_costs_are_relative_to_the_base_forget() -> None:
    bc = fb.BranchConfig(forgets=(0.0, 0.5), steps=4, every=2, horizon=2, workers=2)
    data = fb.collect_branched(_cells(), _zero, bc, 0.15)
    assert data.forgets.tolist() == [0.0, 0.15, 0.5]
    assert data.obs.shape[0] == data.cost.shape[0] == 2 * 3  # 2 branch points, 3 arms
    assert np.all(data.cost[:, 1] == 1.0) and np.all(np.isfinite(data.cost))


@pytest.mark.slow
def test_train_with_a_branched_refit_records_it(tmp_path: Path) -> None:
    cfg = copy.deepcopy(load_train_config())
    cfg["runner"]["actor"]["hidden_dims"] = [16, 16]
    cfg["training"].update(
        {
            "arms_per_cell": [1, 2],
            "baseline_steps": 10,
            "imitation": {"steps": 20, "horizon": 5, "epochs": 2, "forgets": [0.0, 0.15]},
            "branching": {"steps": 6, "every": 3, "horizon": 3, "forgets": [0.0, 0.6]},
        }
    )
    cfg["regimes"] = {"horizon": [8, 10], "validation_count": 5}
    lines: list[str] = []
    res = train(cfg, iterations=0, log_dir=tmp_path / "run", log=lines.append)
    assert any(s.startswith("branching: 6 samples") for s in lines), lines
    _, meta = load_actor(res.checkpoint)
    assert meta["branching"]["samples"] == 6 and meta["imitation"]["samples"] > 0
