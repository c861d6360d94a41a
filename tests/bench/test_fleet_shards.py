"""`fleetcal bench fleet --shards ... --routers ...` as docs/fleet.md shows it, with a tiny
fleet and a short window: every router, shard and simulator is a process of its own, each
reports its CPU, records cross the routers without loss, and nothing is left running."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

ROOT = Path(__file__).resolve().parents[2]
FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(240)]


def _doc_command() -> list[str]:
    text = (ROOT / "docs" / "fleet.md").read_text()
    (line,) = re.findall(r"^\s*(fleetcal bench fleet .*--shards .*)$", text, flags=re.M)
    return shlex.split(line)[1:]


def _set(argv: list[str], option: str, value: str) -> list[str]:
    i = argv.index(option)
    return [*argv[: i + 1], value, *argv[i + 2 :]]


def test_sharded_bench_runs_as_documented_small(tmp_path):
    argv = _doc_command()
    assert "--routers" in argv
    argv = _set(_set(_set(argv, "--robots", "40"), "--duration-s", "3"), "--out", str(tmp_path))
    argv = _set(argv, "--shards", "2")
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    out = subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=200)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads((tmp_path / "bench_fleet_shards.json").read_text())
    (row,) = res["rows"]
    routers = int(argv[argv.index("--routers") + 1])
    assert (row["robots"], row["shards"], row["routers"]) == (40, 2, routers)
    names = set(row["cpu_pct"])
    assert {f"router{r}" for r in range(routers)} | {"shard0", "shard1"} <= names
    assert {n for n in names if n.startswith("sim")}, names
    assert row["published"] > 0 and row["lost"] == 0, row
    assert row["decisions"] > 0 and row["p99_ms"] is not None
    assert res["stamp"]["git_commit"]
    assert "robots=    40 shards=2" in out.stdout
    left = {p.pid for p in psutil.Process().children(recursive=True)} - before
    assert not left


def test_bad_sharded_options_are_one_line_exit_2():
    for extra in (["--shards", "0"], ["--shards", "2", "--routers", "0"]):
        out = subprocess.run(
            [FLEETCAL, "bench", "fleet", "--robots", "10", *extra],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert out.returncode == 2, out
        assert len(out.stderr.strip().splitlines()) == 1, out.stderr
