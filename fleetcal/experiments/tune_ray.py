"""The tuning search on Ray Tune: one trial per (scenario, grid point), a grid search, each
trial scoring its point over every seed (tuning.run_trial). Loaded only by `fleetcal tune`.

Tune keeps its own record of the experiment under <out>/ray_tune/search (its trial folders
and experiment state); trials.jsonl and best.json (tuning.write_search) are the readable one.
Trial actors are reused, so fleetcal is imported and its kernels compiled once per CPU, not
once per trial.
"""

from __future__ import annotations

import logging
from typing import Any

from ray import tune

from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.provenance import git_commit
from fleetcal.experiments.ray_engine import RayEngine
from fleetcal.experiments.tuning import TuneRequest, run_trial

METRIC = "e_t_mm"


def _trainable(config: dict[str, Any]) -> None:
    job = config["job"]
    score = run_trial(job["scenario"], job["row"], config["seeds"], config["commit"])
    tune.report({METRIC: score[METRIC], "detail": score})


#: Tune's lines after a Ctrl-C that `fleetcal tune`'s own line replaces: its Python way back
#: (the command's is the same command with --resume), and one line per trial that never
#: started (the command counts the finished ones)
_AFTER_CTRL_C = {
    "ray.tune.tune": "Tuner.restore(",
    "ray.tune.analysis.experiment_analysis": "Failed to fetch metrics for",
}


class _TunesLinesAfterCtrlC(logging.Filter):
    """Drops the _AFTER_CTRL_C lines of Tune."""

    def filter(self, record: logging.LogRecord) -> bool:
        return _AFTER_CTRL_C.get(record.name, "\0") not in record.getMessage()


def search(
    req: TuneRequest, rows: list[CalibratorEntry], jobs: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], str | None]:
    """Every finished trial of jobs ({scenario file, row, digests}): its config (scenario,
    grid point and its index) and its score; and the first failed trial's error (None: none
    failed). A Ctrl-C stops Tune, which then returns the trials that finished: fewer than
    the jobs."""
    engine = RayEngine.connect(req.address, req.workers, needed_by="fleetcal tune")
    hint = _TunesLinesAfterCtrlC()
    for name in _AFTER_CTRL_C:
        logging.getLogger(name).addFilter(hint)
    try:
        tuner = tune.Tuner(
            _trainable,
            param_space={
                "job": tune.grid_search(jobs),
                "seeds": req.seeds,
                "commit": git_commit(),
            },
            tune_config=tune.TuneConfig(
                reuse_actors=True,
                trial_dirname_creator=lambda t: f"trial_{t.trial_id}",
            ),
            run_config=tune.RunConfig(
                name="search",
                storage_path=str((req.out_dir / "ray_tune").resolve()),
                verbose=0,
                failure_config=tune.FailureConfig(max_failures=0),
            ),
        )
        results = tuner.fit()
        trials, failed = [], None
        names = [r.name for r in rows]
        for result in results:
            if result.error is not None:  # kept for the caller to write the others first
                first = (str(result.error).strip().splitlines() or ["trial failed"])[-1][:200]
                failed = failed or f"a trial failed: {first}"
                continue
            cfg, metrics = result.config, result.metrics or {}
            if cfg is None or "detail" not in metrics:  # stopped before it reported
                continue
            job = cfg["job"]
            trials.append(
                {
                    **job,  # scenario, row, and the file and code digests --resume checks
                    "index": names.index(job["row"]["name"]),
                    "seeds": cfg["seeds"],
                    **metrics["detail"],
                }
            )
        return trials, failed
    finally:
        for name in _AFTER_CTRL_C:
            logging.getLogger(name).removeFilter(hint)
        engine.close()
