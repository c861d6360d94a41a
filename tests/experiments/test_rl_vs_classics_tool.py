"""tools/rl_vs_classics.py refuses a bad row before the first episode, in one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("row", "expected"),
    [
        ("mhe_elastic:window_robust_um=3", "field 'options.window_robust_um' unknown option"),
        ("lm:max_nfev=1.5", "lm[max_nfev 1.5]: field 'options.max_nfev' Input should be a valid"),
        ("nosuch", "'nosuch': Input should be 'lm'"),
        ("mhe_elastic:forget=[", "'mhe_elastic:forget=[': the value of 'forget' is not YAML"),
    ],
)
def test_a_bad_row_is_one_line_and_exit_2(row: str, expected: str) -> None:
    run = subprocess.run(
        [
            sys.executable,
            "tools/rl_vs_classics.py",
            "scenarios/quickstart.yaml",
            "--calibrators",
            row,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --calibrators: ")
    assert expected in lines[0]
    assert run.stdout == ""
