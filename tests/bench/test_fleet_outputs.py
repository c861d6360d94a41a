"""`fleetcal bench fleet` says before it runs that it will replace an earlier result in --out
(as run and factory do), and a single size plots without matplotlib's warnings."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.network, pytest.mark.timeout(240)]


def _bench(out, robots: str) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "fleetcal", "bench", "fleet", "--robots", robots]
    argv += ["--duration-s", "2", "--out", str(out)]
    return subprocess.run(argv, capture_output=True, text=True, timeout=200)


def test_a_second_run_names_the_result_it_replaces(tmp_path):
    first = _bench(tmp_path, "2")
    assert first.returncode == 0, first.stderr
    assert "warning" not in first.stderr.lower(), first.stderr  # one size: no ylim warning
    second = _bench(tmp_path, "3")
    assert second.returncode == 0, second.stderr
    want = f"warning: {tmp_path / 'bench_fleet.json'} exists; this benchmark replaces it"
    assert want in second.stderr, second.stderr
    assert [
        r["robots"] for r in json.loads((tmp_path / "bench_fleet.json").read_text())["rows"]
    ] == [3]
