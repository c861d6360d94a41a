"""A local Ray that cannot start (its session folder cannot be made) is one line naming what
needed Ray, exit 2, before any episode or trial: `run --engine ray` and `tune` alike."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (
            ["run", "quickstart", "--engine", "ray", "--episodes", "1", "--iterations", "2"],
            "--engine",
        ),
        (["tune", "static_point_ur5", "--seeds", "1", "--kinds", "lm"], "fleetcal tune"),
    ],
)
def test_a_ray_that_cannot_start_is_one_line(tmp_path, argv, names):
    env = dict(os.environ, RAY_TMPDIR="/proc/no_such_folder", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(
        [FLEETCAL, *argv, "--out", str(tmp_path / "o")], capture_output=True, text=True,
        env=env, timeout=240, cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 2, out.stderr[-2000:]
    line = out.stderr.strip().splitlines()[-1]
    assert line.startswith(f"error: {names}: cannot start a local Ray: "), line
    assert "/proc/no_such_folder" in line and "RAY_TMPDIR" in line
    assert "Traceback" not in out.stderr
