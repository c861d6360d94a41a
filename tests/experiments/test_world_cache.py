"""Worlds kept between runs of one process (`fleetcal tune`'s trials): a row scored on a kept
world gets the record it gets on a fresh one, an edited file is simulated anew, and a
released world refuses the closing truths it no longer has."""

from __future__ import annotations

from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.recorded_world import RecordedWorld
from fleetcal.experiments.suite import row_identity, run_seed
from fleetcal.experiments.world_cache import WorldCache

SCENARIO = """name: kept_worlds
episodes: 1
iterations: 6
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 27, per_iteration: 4}
validation: {count: 5}
"""
ROWS = [CalibratorEntry(name="lm", kind="lm"), CalibratorEntry(name="ekf", kind="ekf")]


def _rows(rec: dict) -> dict:
    return {name: (row["identity"], row["trace_mm"]) for name, row in rec["rows"].items()}


def test_rows_on_kept_worlds_get_the_records_of_fresh_ones(tmp_path: Path) -> None:
    path = tmp_path / "kept.yaml"
    path.write_text(SCENARIO)
    idents = [row_identity(e) for e in ROWS]
    cache = WorldCache(capacity=4)
    for seed in (0, 1):
        together = run_seed(path, ROWS, idents, seed)  # both rows on one fresh world
        apart = {}
        for entry, ident in zip(ROWS, idents, strict=True):  # one row at a time, as tune does
            apart.update(_rows(run_seed(path, [entry], [ident], seed, worlds=cache)))
        assert apart == _rows(together)
    assert (cache.misses, cache.hits, len(cache)) == (2, 2, 2)
    path.write_text(SCENARIO.replace("iterations: 6", "iterations: 5"))  # an edited file
    rec = run_seed(path, ROWS[:1], idents[:1], 0, worlds=cache)
    assert cache.misses == 3 and len(rec["rows"]["lm"]["trace_mm"][0]) == 6


def test_the_oldest_world_goes_first(tmp_path: Path) -> None:
    path = tmp_path / "kept.yaml"
    path.write_text(SCENARIO)
    cache = WorldCache(capacity=2)
    for episode in (0, 1, 0, 2):
        cache.get(path, "d", episode)
    assert (cache.misses, cache.hits, len(cache)) == (3, 1, 2)
    cache.get(path, "d", 0)  # kept: used after episode 1
    assert cache.hits == 2
    cache.fit(1)
    assert cache.capacity == 2  # fit only grows


def test_an_unbuildable_world_is_kept_as_its_reason(tmp_path: Path) -> None:
    path = tmp_path / "far.yaml"
    far = "{id: r0, model: ur5, region: {center_m: [3.0, 0, 0.3], size_m: [0.2, 0.2, 0.2]}}"
    path.write_text(SCENARIO.replace("{id: r0, model: ur5}", far))
    cache = WorldCache()
    rec = run_seed(path, ROWS[:1], [row_identity(ROWS[0])], 0, worlds=cache)
    assert rec["skipped"] and "unreachable" in rec["skipped"] and rec["rows"] == {}
    again = run_seed(path, ROWS[1:], [row_identity(ROWS[1])], 0, worlds=cache)
    assert again["skipped"] == rec["skipped"] and cache.hits == 1


def test_a_released_world_refuses_the_closing_truths(tmp_path: Path) -> None:
    path = tmp_path / "kept.yaml"
    path.write_text(SCENARIO)
    loaded = load_scenario(path)
    world = RecordedWorld(loaded, 0)
    world.release()
    run_episode(loaded, ROWS[1], 0, closing_scores=False, world=world)  # rows still read it
    with pytest.raises(RuntimeError, match="released"):
        run_episode(loaded, ROWS[1], 0, world=world)


def test_a_missing_file_is_the_usual_one_line_error(tmp_path: Path) -> None:
    gone = tmp_path / "gone.yaml"
    for worlds in (None, WorldCache()):
        with pytest.raises(ConfigError, match=r"gone\.yaml"):
            run_seed(gone, ROWS[:1], [row_identity(ROWS[0])], 0, worlds=worlds)
