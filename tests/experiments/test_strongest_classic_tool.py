"""tools/strongest_classic.py joins suite runs per world, refuses runs of other worlds, and
judges the candidate against each scenario's lowest-E_T classic."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "strongest_classic.py"


def _trace(level_mm: float) -> list[list[float]]:
    """A one-arm trace that converges at once to level_mm."""
    return [[2.0] + [level_mm] * 20]


def _record(file: str, seed: int, rows: dict[str, float]) -> dict:
    return {
        "file": file,
        "seed_index": seed,
        "skipped": None,
        "disturbances": [],
        "robot_ids": ["r0"],
        "rows": {name: {"trace_mm": _trace(v)} for name, v in rows.items()},
    }


def _run_folder(path: Path, records: list[dict]) -> Path:
    path.mkdir()
    (path / "episodes.jsonl").write_text("\n".join(json.dumps(r) for r in records) + "\n")
    return path


def _tool(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(TOOL), *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_the_strongest_classic_is_chosen_per_scenario_over_joined_runs(tmp_path) -> None:
    seeds = range(4)
    a = _run_folder(
        tmp_path / "a",
        [_record(f, s, {"mhe_fading": 0.2, "lm": 0.15 if f == "x" else 0.3}) for f in "xy"
         for s in seeds],
    )  # fmt: skip
    b = _run_folder(
        tmp_path / "b",
        [_record(f, s, {"mhe_fading": 0.2, "cand": 0.1, "learned": 0.01}) for f in "xy"
         for s in seeds],
    )  # fmt: skip
    run = _tool("--candidate", "cand", "--exclude", "learned", str(a), str(b))
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    x = next(line for line in lines if line.startswith("x "))
    y = next(line for line in lines if line.startswith("y "))
    assert " lm " in x and " mhe_fading " in y  # the lowest mean E_T of each scenario
    assert "learned" not in run.stdout
    assert "below on 2/2 scenarios" in lines[-1]


def test_runs_of_other_worlds_are_refused_in_one_line(tmp_path) -> None:
    a = _run_folder(tmp_path / "a", [_record("x", 0, {"mhe_fading": 0.2, "lm": 0.3})])
    b = _run_folder(tmp_path / "b", [_record("x", 0, {"mhe_fading": 0.25, "cand": 0.1})])
    run = _tool("--candidate", "cand", str(a), str(b))
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert lines == [f"strongest_classic: {b}: x seed 0: 'mhe_fading' differs"]


def test_a_folder_without_records_is_named(tmp_path) -> None:
    run = _tool("--candidate", "cand", str(tmp_path))
    assert run.returncode == 2
    assert run.stderr.strip() == (
        f"strongest_classic: {tmp_path}: no episodes.jsonl (expected a suite run folder)"
    )
