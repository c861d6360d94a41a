"""One test per bad-input class: a clear message naming file, line and field, exit code 2,
no traceback, and no results.json left looking complete."""

import subprocess
import sys
from pathlib import Path

import pytest

GOOD = """name: bad_input
episodes: 1
iterations: 2
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, count: 27, per_iteration: 4}
validation: {count: 5}
"""


def _run(tmp_path: Path, text: str, *extra: str):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fleetcal.cli.main",
            "run",
            str(path),
            "--out",
            str(out),
            "--no-plots",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    assert not (out / "results.json").exists()
    return proc, " ".join(proc.stderr.split())


def test_good_scenario_runs(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fleetcal.cli.main",
            "run",
            str(_write(tmp_path, GOOD)),
            "--out",
            str(tmp_path / "ok"),
            "--no-plots",
            "--calibrators",
            "lm",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "ok" / "results.json").exists()


def _write(tmp_path, text):
    p = tmp_path / "good.yaml"
    p.write_text(text)
    return p


def test_yaml_syntax_error(tmp_path):
    proc, err = _run(tmp_path, GOOD.replace("cell:\n", "cell: [\n"))
    assert proc.returncode == 2
    assert "scenario.yaml:" in err and "YAML syntax error" in err


def test_wrong_type(tmp_path):
    proc, err = _run(tmp_path, GOOD.replace("iterations: 2", "iterations: many"))
    assert proc.returncode == 2
    assert "scenario.yaml:3" in err and "'iterations'" in err


def test_unknown_key(tmp_path):
    proc, err = _run(tmp_path, GOOD.replace("episodes: 1", "episodes: 1\nepisodez: 4"))
    assert proc.returncode == 2
    assert "'episodez'" in err and "unknown key" in err and "scenario.yaml:3" in err


def test_missing_robot_file(tmp_path):
    proc, err = _run(tmp_path, GOOD.replace("model: ur5", "model: arms/missing.yaml"))
    assert proc.returncode == 2
    assert "cell.robots.0.model" in err and "missing.yaml" in err and "scenario.yaml:6" in err


def test_negative_noise(tmp_path):
    text = GOOD.replace("cell:\n", "cell:\n  tracker: {radial_um: -5}\n")
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "cell.tracker.radial_um" in err and "greater than 0" in err


@pytest.mark.parametrize("text_or_flag", ["file", "flag"])
def test_zero_episodes(tmp_path, text_or_flag):
    if text_or_flag == "file":
        proc, err = _run(tmp_path, GOOD.replace("episodes: 1", "episodes: 0"))
        assert "'episodes'" in err and "scenario.yaml:2" in err
    else:
        proc, err = _run(tmp_path, GOOD, "--episodes", "0")
        assert "--episodes" in err
    assert proc.returncode == 2


def test_base_pose_out_of_reach(tmp_path):
    text = GOOD.replace(
        "{id: r0, model: ur5}",
        "{id: r0, model: ur5, region: {center_m: [3.0, 0, 0.3], size_m: [0.2, 0.2, 0.2]}}",
    )
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "cell.robots.0" in err and "unreachable" in err


def test_unknown_calibrator_option(tmp_path):
    text = GOOD + "calibrators:\n  - {name: lm, kind: lm, options: {windw: 5}}\n"
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "calibrators.0.options.windw" in err


def test_field_of_another_disturbance_type(tmp_path):
    text = GOOD + "disturbances:\n  - {type: joint_fault, start: 1, delta_K: 10}\n"
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "disturbances.0.delta_K" in err and "joint_fault" in err and "scenario.yaml:" in err


def test_disturbance_for_an_unknown_robot_names_its_field(tmp_path):
    text = GOOD + "disturbances:\n  - {type: burst, start: 1, robots: [r9]}\n"
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "disturbances.0.robots" in err and "'r9'" in err and "Value error" not in err


@pytest.mark.parametrize("content", [None, b"not a torch file"])
def test_unusable_policy_checkpoint(tmp_path, content):
    if content is not None:
        (tmp_path / "policy.pt").write_bytes(content)
    text = GOOD + "calibrators:\n  - {name: rl, kind: rl, options: {checkpoint: policy.pt}}\n"
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "calibrators.0.options.checkpoint" in err
    # a relative checkpoint is looked up beside the scenario file, as robot files are
    assert str(tmp_path / "policy.pt") in err or "not a usable policy checkpoint" in err


def test_a_key_written_twice(tmp_path):
    proc, err = _run(tmp_path, GOOD.replace("iterations: 2", "iterations: 2\niterations: 3"))
    assert proc.returncode == 2
    assert "scenario.yaml:4" in err and "'iterations' written twice (lines 3 and 4)" in err


def test_a_disturbance_after_the_last_iteration(tmp_path):
    text = GOOD + "disturbances:\n  - {type: joint_fault, start: 5}\n"
    proc, err = _run(tmp_path, text)
    assert proc.returncode == 2
    assert "'disturbances.0.start'" in err and "5 never happens" in err and "0-1" in err
