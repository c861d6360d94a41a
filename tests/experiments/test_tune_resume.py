"""`fleetcal tune --resume` keeps a trial for the same scenario file, grid point and seed
count, and runs the rest (pure logic: no Ray)."""

import json
from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.experiments.tuning import TuneRequest, all_jobs, grid, kept_trials, write_trials


def _req(tmp_path: Path, seeds: int = 2) -> TuneRequest:
    files = [tmp_path / "a.yaml", tmp_path / "b.yaml"]
    for f in files:
        if not f.exists():
            f.write_text(f"name: {f.stem}\n")
    return TuneRequest(files, tmp_path / "out", seeds)


def _trial(job: dict, seeds: int, index: int) -> dict:
    return {**job, "index": index, "seeds": seeds, "e_t_mm": 0.1, "e_t_mm_per_seed": [0.1]}


def test_kept_trials_are_those_of_this_grid_and_seed_count(tmp_path):
    rows = grid(["iterative_jacobian"])
    req = _req(tmp_path)
    jobs = all_jobs(req, rows)
    assert len(jobs) == 2 * len(rows)
    assert kept_trials(req, jobs) == ([], jobs, 0)  # nothing there yet
    done = [_trial(j, 2, i) for i, j in enumerate(jobs[:3])]
    stale = _trial(jobs[3], 3, 3)  # another seed count: run again
    write_trials(req, [*done, stale])
    kept, todo, other = kept_trials(req, jobs)
    assert other == 1  # the other seed count's
    assert sorted(json.dumps(t, sort_keys=True) for t in kept) == sorted(
        json.dumps(t, sort_keys=True) for t in done
    )
    assert todo == jobs[3:]
    (tmp_path / "a.yaml").write_text("name: a\nseed: 3\n")  # an edited file: its trials rerun
    jobs = all_jobs(req, rows)
    assert kept_trials(req, jobs) == ([], jobs, 4)  # the three kept ones were all of a.yaml


def test_a_file_that_is_not_trials_is_named(tmp_path):
    req = _req(tmp_path)
    (req.out_dir).mkdir()
    (req.out_dir / "trials.jsonl").write_text('{"file": "x"}\n')
    with pytest.raises(ConfigError) as exc:
        kept_trials(req, all_jobs(req, grid(["lm"])))
    assert "trials.jsonl:1" in exc.value.describe() and "not a trials file" in exc.value.describe()


def test_rays_own_resume_line_is_left_out_and_nothing_else():
    import logging

    from fleetcal.experiments.tune_ray import _TunesLinesAfterCtrlC

    def record(msg: str, name: str = "ray.tune.tune") -> logging.LogRecord:
        return logging.LogRecord(name, logging.WARNING, "tune.py", 1, msg, None, None)

    rays = "Experiment has been interrupted, but the most recent state was saved.\n"
    rays += 'Resume experiment with: Tuner.restore(path="/x/ray_tune/search", trainable=...)'
    assert not _TunesLinesAfterCtrlC().filter(record(rays))
    assert _TunesLinesAfterCtrlC().filter(record("Total run time: 3.20 seconds"))
    unstarted = "Failed to fetch metrics for 13 trial(s):\n- _trainable_1: FileNotFoundError"
    assert not _TunesLinesAfterCtrlC().filter(
        record(unstarted, "ray.tune.analysis.experiment_analysis")
    )
    assert _TunesLinesAfterCtrlC().filter(record(unstarted))  # another logger's: kept
