"""--engine ray computes the very numbers --engine local does, on a real 2-CPU Ray cluster:
same paired seeds, bitwise-equal traces and metrics (only the measured timings differ)."""

import json
from pathlib import Path

import pytest

from fleetcal.cli.main import main
from fleetcal.experiments.engine import EngineSpec, open_engine
from fleetcal.experiments.suite import SuiteRequest, read_records, run_suite, suite_episode
from fleetcal.policies.tuning_grid import DEFAULT_CLASSICS, oracle_grid

SCENARIO = """name: ray_small
seed: 5
episodes: 3
iterations: 4
cell:
  robots:
    - {id: r0, model: irb120}
poses: {program: grid, count: 27, per_iteration: 6}
validation: {count: 6}
disturbances:
  - {type: joint_fault, start: 2, joint: 3, offset_deg: 0.1}
calibrators:
  - {name: lm, kind: lm}
  - {name: ekf, kind: ekf}
"""
TIMINGS = ("update_ms_mean", "update_ms_max")

pytestmark = [pytest.mark.ray, pytest.mark.usefixtures("ray_cluster")]


def _episodes(path: Path) -> list[dict]:
    eps = json.loads(path.read_text())["episodes"]
    for e in eps:
        for r in e["robots"]:
            for k in TIMINGS:
                r.pop(k)
    return eps


def test_run_ray_equals_local(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(SCENARIO)
    for engine in ("local", "ray"):
        argv = ["run", str(scenario), "--out", str(tmp_path / engine), "--no-plots"]
        assert main([*argv, "--engine", engine]) == 0
    local, ray_ = (_episodes(tmp_path / e / "results.json") for e in ("local", "ray"))
    assert [(e["calibrator"], e["episode"]) for e in ray_] == [
        (c, ep) for c in ("lm", "ekf") for ep in range(3)
    ]
    assert ray_ == local
    assert json.loads((tmp_path / "ray" / "results.json").read_text())["engine"] == "ray"


def test_suite_ray_equals_local(tmp_path):
    suite = tmp_path / "suite"
    suite.mkdir()
    (suite / "a.yaml").write_text(SCENARIO.replace("episodes: 3\n", ""))
    rows = {}
    for engine in ("local", "ray"):
        req = SuiteRequest(suite, tmp_path / engine, seeds=2, include_rl=False, engine=engine)
        recs = read_records(run_suite(req, log=lambda _: None))
        assert sorted(recs) == [("a", 0), ("a", 1)]
        rows[engine] = {
            k: {n: r["trace_mm"] for n, r in rec["rows"].items()} for k, rec in recs.items()
        }
    assert len(rows["ray"][("a", 0)]) == len(DEFAULT_CLASSICS) + len(oracle_grid())
    assert rows["ray"] == rows["local"]


def test_a_task_error_reaches_the_caller_unwrapped():
    with (
        open_engine(EngineSpec("ray", 2)) as engine,
        pytest.raises(ValueError, match="outside"),
    ):
        list(engine.imap(suite_episode, [(0,), (-1,)]))


def test_evaluate_scenario_ray_equals_local(tmp_path):
    from fleetcal.experiments.evaluation import evaluate

    scenario = tmp_path / "s.yaml"
    scenario.write_text(SCENARIO.replace("episodes: 3", "episodes: 2"))
    reports = [evaluate(scenario, engine=EngineSpec(e, 2)) for e in ("local", "ray")]
    for report in reports:  # update times are measured, not computed
        for robots in report["results"].values():
            for r in robots.values():
                r.pop("ms")
    assert set(reports[1]["results"]) == {"lm", "ekf", "rl"}
    assert reports[1] == reports[0]


def test_only_the_default_token_notice_is_dropped():
    """A local cluster's token-auth notice (Ray's default, nothing to do) is filtered; the
    warning that authentication is off still reaches the user."""
    import logging

    from fleetcal.experiments.ray_engine import _TokenNoticeFilter

    def record(msg: str) -> logging.LogRecord:
        return logging.LogRecord("ray", logging.WARNING, __file__, 1, msg, None, None)

    from ray._private.authentication import authentication_token_setup

    from fleetcal.experiments.ray_engine import _TOKEN_LOGGER

    assert authentication_token_setup.logger.name == _TOKEN_LOGGER  # the filter's logger
    keep = _TokenNoticeFilter().filter
    assert not keep(record("Token authentication is enabled for this Ray cluster. Set ..."))
    assert keep(record("Token authentication is disabled for this Ray cluster. Anyone ..."))
