"""tools/crb_check.py and tools/ablation.py refuse bad input in one line, from any folder,
before their first episode."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def _fails(tmp_path: Path, tool: str, *args: str) -> str:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, str(TOOLS / tool), *args]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert out.stdout == ""
    return out.stderr.strip()


@pytest.mark.parametrize(
    ("tool", "args", "line"),
    [
        ("crb_check.py", ["--seeds", "0"], "error: --seeds: must be >= 1 (got 0)"),
        (
            "crb_check.py",
            ["--robot", "ur6"],
            "error: --robot: expected one of ['ur5', 'irb120'], got 'ur6'",
        ),
        ("ablation.py", ["--workers", "0"], "error: --workers: must be >= 1 (got 0)"),
        (
            "ablation.py",
            ["--table-from", "no.json"],
            "error: --table-from: no.json: cannot read: No such file or directory",
        ),
    ],
)
def test_bad_input_is_one_line(tmp_path, tool, args, line):
    assert _fails(tmp_path, tool, *args) == line
