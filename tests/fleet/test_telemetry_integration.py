"""Telemetry from the two robot-side producers, against a coordinator subprocess on 127.0.0.1:
`fleetcal run --telemetry` (a separate process) and the PettingZoo env wrapper."""

import json
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from fleet_procs import wait_for

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]

ROOT = Path(__file__).resolve().parents[2]
QUICKSTART = ROOT / "scenarios" / "quickstart.yaml"


def _http_status(coord) -> dict:
    url = f"http://127.0.0.1:{coord.http_port}/status.json"
    with urllib.request.urlopen(url, timeout=5) as r:
        return json.loads(r.read())


def test_fleetcal_run_with_telemetry_reaches_the_coordinator(coordinator, tmp_path):
    coord = coordinator({"stale_after_s": 30.0})  # the default site on both sides
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fleetcal.cli.main",
            "run",
            str(QUICKSTART),
            "--episodes",
            "1",
            "--iterations",
            "4",
            "--calibrators",
            "lm",
            "--no-plots",
            "--out",
            str(tmp_path / "run"),
            "--telemetry",
            coord.endpoint,
        ],
        capture_output=True,
        text=True,
        timeout=45,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]

    def seen():
        st = _http_status(coord)
        r0 = st["robots"].get("quickstart.r0")
        return st if r0 and r0["seq"] >= 1 else None

    st = wait_for(seen, 10.0, what="quickstart.r0 in /status.json")
    r0 = st["robots"]["quickstart.r0"]
    assert r0["cell"] == "quickstart"
    assert r0["error_mm"] > 0
    assert st["counters"]["records_ingested"] >= 2
    assert coord.status()["robots"]["quickstart.r0"]["cell"] == "quickstart"  # queryable agrees
    assert "warning" not in proc.stdout + proc.stderr


def test_env_wrapper_publishes_and_obeys(coordinator):
    from fleetcal.cells import work_cell_v0
    from fleetcal.experiments.env_telemetry import TelemetryParallelEnv

    # a limit no arm meets: the coordinator orders a recalibration, the wrapper acks it
    coord = coordinator(
        {
            "site": "envsite",
            "stale_after_s": 30.0,
            "triggers": {"limit_mm": 0.001, "use_cusum": False, "use_ewma": False},
        }
    )
    env = TelemetryParallelEnv(
        work_cell_v0.parallel_env(str(QUICKSTART), workspace=None, max_cycles=30),
        coord.endpoint,
        site="envsite",
        cell="envcell",
    )
    try:
        env.reset(seed=0)
        zero = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.possible_agents}
        for _ in range(4):
            env.step(zero)

        def ordered():
            env.obey()
            return env.calibrations["r0"] >= 1

        wait_for(ordered, 15.0, every_s=0.05, what="a recalibrate command reaching the env")
        assert env.published == 4
        st = wait_for(
            lambda: (s := coord.status())["counters"].get("acks_done") and s,
            10.0,
            what="the done ack",
        )
        assert st["robots"]["r0"]["cell"] == "envcell"
        assert st["robots"]["r0"]["error_mm"] > 0
    finally:
        env.close()
