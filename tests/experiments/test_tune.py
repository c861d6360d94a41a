"""`fleetcal tune` on a real 2-CPU Ray cluster: its best grid point is the brute-force best on
E_T over the same paired seeds, every trial is recorded, and it names the suite's oracle."""

import json
from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cli.main import main
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.suite import suite_episode
from fleetcal.experiments.tuning import grid

# Each test runs the whole tuning grid on a Ray cluster: a hang guard well above its minutes.
pytestmark = [pytest.mark.ray, pytest.mark.usefixtures("ray_cluster"), pytest.mark.timeout(900)]

TINY = """name: tiny_{n}
seed: {seed}
iterations: 4
cell:
  robots:
    - {{id: r0, model: {robot}}}
poses: {{program: grid, count: 27, per_iteration: 6}}
validation: {{count: 6}}
disturbances:
  - {{type: joint_fault, start: 2, joint: 3, offset_deg: 0.1}}
"""


def _suite(tmp_path: Path) -> Path:
    d = tmp_path / "suite"
    d.mkdir()
    (d / "a.yaml").write_text(TINY.format(n="a", seed=5, robot="irb120"))
    (d / "b.yaml").write_text(TINY.format(n="b", seed=6, robot="ur5"))
    return d


def _brute_force(path: Path, kinds: list[str], seeds: int) -> tuple[str, float]:
    """Every grid point on every seed, E_T = mean error after each update, lowest mean wins."""
    loaded = load_scenario(path)
    means = {}
    for entry in grid(kinds):
        e_t = [
            np.mean(run_episode(loaded, entry, suite_episode(i)).trace_mm[:, 1:])
            for i in range(seeds)
        ]
        means[entry.name] = float(np.mean(e_t))
    best = min(means, key=means.__getitem__)
    assert len(set(np.round(list(means.values()), 4))) > 1, "a grid without a winner tests nothing"
    return best, means[best]


def test_tune_best_is_the_brute_force_best(tmp_path):
    suite, out = _suite(tmp_path), tmp_path / "tune"
    argv = ["tune", str(suite), "--seeds", "2", "--kinds", "iterative_jacobian"]
    assert main([*argv, "--out", str(out)]) == 0
    doc = json.loads((out / "best.json").read_text())
    trials = [json.loads(ln) for ln in (out / "trials.jsonl").read_text().splitlines()]
    assert len(trials) == 2 * 4  # scenarios x grid points, each with its config and score
    assert all(len(t["e_t_mm_per_seed"]) == 2 and t["row"]["kind"] == "iterative_jacobian"
               for t in trials)  # fmt: skip
    assert (out / "ray_tune" / "search").is_dir()  # Tune's own record of the experiment
    for stem in ("a", "b"):
        name, e_t = _brute_force(suite / f"{stem}.yaml", ["iterative_jacobian"], 2)
        best = doc["scenarios"][stem]["best"]
        assert best["name"] == name
        assert best["e_t_mm"] == pytest.approx(e_t, abs=1e-4)  # the suite rounds traces


def test_tune_names_the_suite_oracle(tmp_path):
    suite, out = _suite(tmp_path), tmp_path / "tune"
    assert main(["tune", str(suite), "--scenarios", "a", "--seeds", "1", "--out", str(out)]) == 0
    tuned = json.loads((out / "best.json").read_text())["scenarios"]["a"]
    kinds = {"lm", "lm_elastic", "iterative_jacobian", "ekf", "ekf_elastic", "mhe_elastic"}
    kinds |= {"mhe_fading", "mhe_bank"}
    assert set(tuned["best_per_kind"]) == kinds
    best = tuned["best"]
    suite_out = tmp_path / "suite_out"
    argv = ["evaluate", "--suite", str(suite), "--scenarios", "a", "--seeds", "1", "--no-rl"]
    assert main([*argv, "--out", str(suite_out)]) == 0
    summary = json.loads((suite_out / "suite.json").read_text())["scenarios"][0]
    assert best["name"] == summary["oracle"]
    assert best["e_t_mm"] == summary["grid_e_t_mm"][summary["oracle"]]["mean"]


def test_tune_resume_runs_only_the_missing_trials_to_the_same_choice(tmp_path, capsys):
    suite, out = _suite(tmp_path), tmp_path / "tune"
    argv = ["tune", str(suite), "--seeds", "1", "--kinds", "iterative_jacobian", "--out", str(out)]
    assert main(argv) == 0
    whole = (out / "trials.jsonl").read_text().splitlines()
    best = json.loads((out / "best.json").read_text())["scenarios"]
    (out / "trials.jsonl").write_text("\n".join(whole[:5]) + "\n")  # as a Ctrl-C leaves it
    (out / "best.json").unlink()
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 0
    assert "5 trials kept from" in capsys.readouterr().out
    again = (out / "trials.jsonl").read_text().splitlines()
    assert [json.loads(x)["e_t_mm_per_seed"] for x in again] == [
        json.loads(x)["e_t_mm_per_seed"] for x in whole
    ]
    assert json.loads((out / "best.json").read_text())["scenarios"] == best
