"""tools/steered_cells_rate.py, as docs/benchmarks.md shows it, at the smallest settings: one
row per K whose rows count the cells' arms, with shares of a step that can be told apart."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "steered_cells_rate.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, str(TOOL), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env, check=False)


def test_one_figure_per_cell_count() -> None:
    out = _run("--cells", "1,3", "--steps", "3", "--warmup", "1")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    assert [(r["cells"], r["rows"]) for r in rows] == [(1, 1), (3, 3)]
    for r in rows:
        assert r["agent_steps_per_cpu_s"] > 0
        assert 0 < r["sims_share"] < 1 and 0 < r["filter_share"] < 1
        assert r["sims_share"] + r["filter_share"] < 1


def test_a_bad_count_is_one_line() -> None:
    out = _run("--cells", "1,x")
    assert out.returncode != 0
    assert out.stderr.strip() == "--cells: expected a comma list of integers, got '1,x'"
