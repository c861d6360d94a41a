"""`fleetcal run --telemetry` feeds a sharded site's coordinator with `--site SITE/GROUP`, and
a run that names the site alone is told the shard's prefix: real processes on 127.0.0.1."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fleet_procs import CoordinatorProc, wait_for

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(300)]

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _run(tmp_path: Path, endpoint: str, site: str) -> subprocess.CompletedProcess:
    argv = ["run", "quickstart", "--episodes", "1", "--iterations", "2", "--calibrators", "lm"]
    argv += ["--no-plots", "--out", str(tmp_path / site.replace("/", "_"))]
    argv += ["--telemetry", endpoint, "--site", site]
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=180)


def test_a_run_feeds_a_shard_and_a_site_alone_is_told_its_prefix(tmp_path):
    coord = CoordinatorProc(tmp_path, {"site": "s1", "group": "g1"}).start()
    coord.site = "s1/g1"  # the shard's keys, its status query's included
    try:
        fed = _run(tmp_path, coord.endpoint, "s1/g1")
        assert fed.returncode == 0, fed.stderr[-2000:]
        assert "warning" not in fed.stderr, fed.stderr[-2000:]
        st = wait_for(
            lambda: (s := coord.status())["counters"].get("records_ingested", 0) >= 2 and s,
            10.0,
            what="the run's records",
        )
        assert st["robots"] and all(r.startswith("quickstart.") for r in st["robots"]), st
        wrong = _run(tmp_path, coord.endpoint, "s1")
        assert wrong.returncode == 0, wrong.stderr[-2000:]
        assert "answers for site 's1/g1', not 's1'" in wrong.stderr, wrong.stderr[-2000:]
        assert "pass --site s1/g1" in wrong.stderr
    finally:
        coord.stop()


def test_the_env_wrapper_feeds_a_shard(tmp_path):
    import numpy as np

    from fleetcal.cells import work_cell_v0
    from fleetcal.experiments.env_telemetry import TelemetryParallelEnv

    coord = CoordinatorProc(tmp_path, {"site": "s2", "group": "g2"}).start()
    coord.site = "s2/g2"
    env = TelemetryParallelEnv(
        work_cell_v0.parallel_env("quickstart", workspace=None, max_cycles=30),
        coord.endpoint,
        site="s2/g2",
        cell="shardcell",
    )
    try:
        env.reset(seed=0)
        zero = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.possible_agents}
        for _ in range(3):
            env.step(zero)
        st = wait_for(
            lambda: (s := coord.status())["counters"].get("records_ingested", 0) >= 3 and s,
            10.0,
            what="the wrapper's records in the shard",
        )
        assert {r["cell"] for r in st["robots"].values()} == {"shardcell"}
    finally:
        env.close()
        coord.stop()
