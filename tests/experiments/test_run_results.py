"""results.json: documented fields, independent of --workers, rebuilt by `fleetcal report`."""

import json
from pathlib import Path

from fleetcal.cli.main import main
from fleetcal.experiments.runner import RunRequest, run_scenario

SCENARIO = """name: results_contract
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


def _scenario(tmp_path: Path) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(SCENARIO)
    return p


def test_results_do_not_depend_on_workers(tmp_path):
    """1 worker (recorded worlds in this process), 3 (a task per world) and 2 (3 worlds do
    not fill 2 workers evenly: a task per calibrator and world) give the same episodes."""
    p = _scenario(tmp_path)

    def episodes(workers: int) -> list:
        doc = run_scenario(RunRequest(p, workers=workers))
        return [
            (e["calibrator"], e["episode"], e["robots"][0]["trace_mm"], e["robots"][0]["iso_ap_mm"])
            for e in doc["episodes"]
        ]

    one = episodes(1)
    assert len(one) == 6 and episodes(3) == one and episodes(2) == one


def test_run_writes_documented_results_and_report_rebuilds(tmp_path, capsys):
    p = _scenario(tmp_path)
    out = tmp_path / "run"
    assert main(["run", str(p), "--out", str(out)]) == 0
    doc = json.loads((out / "results.json").read_text())
    for key in (
        "schema",
        "scenario",
        "calibrators",
        "git_commit",
        "versions",
        "machine",
        "wall_time_s",
        "episodes",
    ):
        assert key in doc
    ep = doc["episodes"][0]
    assert ep["seed"] == {"entropy": 5, "spawn_key": [0]}
    assert len(ep["robots"][0]["trace_mm"]) == 5
    rb = ep["robots"][0]
    assert 0 < rb["crb_mm"] < rb["trace_mm"][-1]  # no estimator beats the bound here
    assert rb["extrapolation_mm"] > 0 and rb["crb_extrapolation_mm"] > rb["crb_mm"]
    for png in ("convergence.png", "final_error.png", "disturbances.png"):
        assert (out / png).stat().st_size > 1000
        (out / png).unlink()
    capsys.readouterr()
    assert main(["report", str(out), str(out)]) == 0
    text = capsys.readouterr().out
    assert "lm" in text and "ekf" in text and "joint_fault" in text
    assert "Comparison of runs" in text
    assert "CRB" in text and "extrap." in text
    assert (out / "convergence.png").exists()


def test_a_task_per_world_only_where_the_worlds_fill_the_workers():
    from fleetcal.experiments.runner import task_per_world

    assert task_per_world(4, 2, None) and task_per_world(7, 2, None)  # even; many rounds
    assert not task_per_world(3, 2, None) and not task_per_world(5, 4, None)
    assert task_per_world(12, 4, None) and not task_per_world(1, 8, None)
    assert not task_per_world(40, 4, "auto")  # a cluster's size is its own
