"""Every command writes under runs/ unless told otherwise; bench core writes its PNG; factory
says when a scenario has no factory settings of its own."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fleetcal.cli.main import build_parser

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


@pytest.mark.parametrize(
    "argv",
    [
        ["bench", "core"],
        ["bench", "cell"],
        ["bench", "fleet"],
        ["render", "quickstart"],
    ],
)
def test_default_out_is_under_runs(argv):
    out = build_parser().parse_args(argv).out
    assert Path(out).parts[0] == "runs", out


def test_factory_default_out_is_under_runs():
    from fleetcal.cli.factory import default_out  # the default depends on the scenario

    assert build_parser().parse_args(["factory", "fleet_factory"]).out is None
    assert default_out("scenarios/fleet_factory.yaml").parts[0] == "runs"


def test_train_writes_into_its_own_run_folder():
    """No --out, no --log-dir: the trainer picks runs/train/<time>/ for both (a second run
    never overwrites the first one's policy)."""
    from fleetcal.policies.training import run_paths

    args = build_parser().parse_args(["train"])
    log_dir, out = run_paths(args.log_dir, args.out, "20261224-000000")
    assert log_dir == Path("runs/train/20261224-000000")
    assert out == log_dir / "calibration_policy.pt"
    assert run_paths(None, None, "later")[1] != out


def test_bench_core_writes_json_and_png(tmp_path):
    proc = subprocess.run(
        [FLEETCAL, "bench", "core", "--models", "ur5", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads((tmp_path / "bench_core.json").read_text())["rows"]
    assert rows[0]["robot"] == "ur5" and rows[0]["cell_step_us"] > 0
    assert (tmp_path / "bench_core.png").stat().st_size > 10_000


def test_factory_says_when_it_uses_the_built_in_floor():
    proc = subprocess.run(
        [FLEETCAL, "factory", "quickstart", "--schedulers", "nope"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = " ".join((proc.stdout + proc.stderr).split())
    assert proc.returncode == 2, out
    assert "no " in out and "quickstart.factory.yml" in out and "built-in floor" in out
