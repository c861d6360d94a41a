"""A tiny fleet_factory comparison end to end: coordinator subprocess, robots in this test's
process, real zenoh on 127.0.0.1. Every arm drifts past a very low limit at once, so the
scheduler must queue them under k-per-cell and the overlap pairs: nothing may be violated."""

import contextlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "fleet_factory.yaml"


def test_tiny_comparison_completes_without_constraint_violations(tmp_path):
    settings = {
        "site": "tinyfactory",
        "cells": [{"name": "cell1", "episode": 0}],
        "commission_iterations": 3,
        "calibration_iterations": 2,
        "k_per_cell": 2,
        "command_wait_s": 0.03,
        "schedulers": {
            "periodic": {
                "triggers": {
                    "use_limit": False,
                    "use_cusum": False,
                    "use_ewma": False,
                    "payload_change_kg": None,
                    "maintenance_period_s": 900,
                }
            },
            "threshold": {
                "triggers": {
                    "use_limit": True,
                    "limit_mm": 0.01,
                    "use_cusum": False,
                    "use_ewma": False,
                    "payload_change_kg": None,
                }
            },
        },
    }
    path = tmp_path / "tiny.factory.yml"
    path.write_text(yaml.safe_dump(settings))
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "fleetcal.cli.factory", "factory", str(SCENARIO)]
    argv += ["--settings", str(path), "--iterations", "12", "--schedulers", "periodic,threshold"]
    # Its own process group: on a timeout the coordinator it started dies with it.
    proc = subprocess.Popen(
        [*argv, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=50)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail("fleetcal factory took over 50 s: " + stderr[-2000:])
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stdout[-3000:] + stderr[-3000:]
    doc = json.loads((out / "factory.json").read_text())
    assert set(doc["schedulers"]) == {"periodic", "threshold"}
    for name, r in doc["schedulers"].items():
        assert r["robot_iterations"] == 3 * 12
        assert r["constraint_violations"]["total"] == 0, name
        assert r["coordinator_constraint_violations"] == 0, name
        assert r["coordinator_exit"] == 0, name
        assert r["calibrations"] >= 1, name
    thr = doc["schedulers"]["threshold"]
    # all three arms past the limit at once: the IRB overlaps both UR5s, so it waited
    assert thr["calibrations_by_reason"].get("limit", 0) >= 3
    assert thr["downtime_fraction"] > 0
    assert "fleet_factory" in stdout
