"""A pip user's install: build the wheel from the tracked files, install it into a fresh venv
(no downloads: the test venv's packages are reached through a .pth file), and run a shipped
scenario by name from a folder outside the repository."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, f"{cmd}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _source_copy(dst: Path) -> Path:
    """The files git would commit (tracked and new, not ignored): no build/ or .venv leftovers."""
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    for rel in files:
        if (ROOT / rel).is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dst / rel)
    return dst


def test_wheel_installs_and_runs_a_shipped_scenario_outside_the_repo(tmp_path):
    src = _source_copy(tmp_path / "src")
    dist = tmp_path / "dist"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(dist),
            str(src),
        ],
        cwd=tmp_path,
    )
    (wheel,) = dist.glob("fleetcal-*.whl")
    with zipfile.ZipFile(wheel) as zf:  # the dashboard is package data
        files = set(zf.namelist())
    for name in ("dashboard.html", "dashboard.js", "dashboard.css"):
        assert f"fleetcal/fleet/web/{name}" in files, name

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    fresh_site = Path(
        _run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp_path
        ).stdout.strip()
    )
    # the test venv's packages, after the fresh venv's own (its .pth files are not run, so the
    # editable fleetcal of the test venv stays out of sight)
    (fresh_site / "test_venv.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run(
        [
            str(py),
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            "--ignore-installed",
            str(wheel),
        ],
        cwd=tmp_path,
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run([str(py), "-c", "import fleetcal; print(fleetcal.__file__)"], elsewhere)
    assert where.stdout.strip().startswith(str(fresh_site)), where.stdout

    fleetcal = str(venv / "bin" / "fleetcal")
    assert _run([fleetcal, "--version"], elsewhere).stdout.strip() == "fleetcal 0.1.0"
    listing = _run([fleetcal, "scenarios"], elsewhere).stdout
    assert "quickstart" in listing and "multi_robot_cell" in listing
    assert str(fresh_site) in listing  # the wheel's own copy, not the repository's
    proc = _run([fleetcal, "run", "quickstart", "--episodes", "1"], elsewhere, timeout=400)
    doc = json.loads((elsewhere / "runs" / "quickstart" / "results.json").read_text())
    assert len(doc["episodes"]) == 10  # lm, iterative_jacobian, ekf, lm_elastic, ekf_elastic,
    # mhe_elastic, mhe_fading, mhe_bank, rl, rl_bank
    assert (elsewhere / "runs" / "quickstart" / "convergence.png").is_file()
    assert "Traceback" not in proc.stderr

    copied = _run([fleetcal, "scenarios", "--copy", "custom_robot", "--to", "mine"], elsewhere)
    assert (elsewhere / "mine" / "robots" / "example_arm.yaml").is_file(), copied.stdout
    names = {p.name for p in (fresh_site / "fleetcal" / "scenarios").glob("*.yaml")}
    assert names == {p.name for p in (ROOT / "scenarios").glob("*.yaml")}
