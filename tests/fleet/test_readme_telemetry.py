"""The README's coordinator pair, run as a new user would: the two commands taken from README.md
verbatim (plus a small episode count, an --out in tmp and, only if 7447 or 9464 is taken on
this machine, free ports), a real coordinator process on 127.0.0.1."""

import json
import re
import shlex
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from fleet_procs import free_port, wait_for

pytestmark = [pytest.mark.network, pytest.mark.slow, pytest.mark.timeout(300)]

ROOT = Path(__file__).resolve().parents[2]
FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


#: past the cell's thermal ramp at iteration 25: a shorter run warns that it lacks it
ITERATIONS = 26
RECORDS = 4 * 3 * ITERATIONS  # 4 arms x 3 calibrators


def _readme_command(prefix: str) -> list[str]:
    """The README line that starts with ``prefix``, split as a shell would (comment dropped)."""
    for line in (ROOT / "README.md").read_text().splitlines():
        if line.startswith(prefix):
            return shlex.split(line, comments=True)
    raise AssertionError(f"README.md has no line starting with {prefix!r}")


def _taken(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _port_or_free(port: int) -> int:
    return free_port() if _taken(port) else port


def _fleetcal(argv: list[str]) -> list[str]:
    assert argv[0] == ".venv/bin/fleetcal"
    return [FLEETCAL, *argv[1:]]


def _status(http_port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{http_port}/status.json", timeout=5) as r:
        return json.loads(r.read())


def test_readme_coordinator_pair_ingests(tmp_path):
    coord_cmd = _readme_command(".venv/bin/fleetcal coordinator")
    run_cmd = _readme_command(".venv/bin/fleetcal run scenarios/multi_robot_cell.yaml --telemetry")
    port, http_port = _port_or_free(7447), _port_or_free(9464)
    coord_cmd = [a.replace(":7447", f":{port}") for a in coord_cmd]
    run_cmd = [a.replace(":7447", f":{port}") for a in run_cmd]
    if http_port != 9464:
        coord_cmd += ["--http-port", str(http_port)]
    log = tmp_path / "coordinator.log"
    with open(log, "w") as f:
        coord = subprocess.Popen(_fleetcal(coord_cmd), cwd=tmp_path, stdout=f, stderr=f)
    try:
        wait_for(lambda: "coordinator started" in log.read_text() or coord.poll(), 30.0)
        assert coord.poll() is None, log.read_text()
        t0 = time.monotonic()
        proc = subprocess.run(
            [
                *_fleetcal(run_cmd),
                "--episodes",
                "1",
                "--iterations",
                str(ITERATIONS),
                "--no-plots",
                "--out",
                str(tmp_path / "run"),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=240,
        )
        out = proc.stdout + proc.stderr
        assert proc.returncode == 0, out[-3000:]
        assert "warning" not in out, out[-3000:]
        st = wait_for(
            lambda: (
                (s := _status(http_port))["counters"].get("records_ingested", 0) >= RECORDS and s
            ),
            10.0,
            what="every record ingested",
        )
        print(f"run with telemetry: {time.monotonic() - t0:.1f} s; counters {st['counters']}")
        c = st["counters"]
        # 4 arms x 3 calibrators x ITERATIONS, all from one cell's four robots
        assert c["records_ingested"] == 4 * 3 * ITERATIONS
        assert c.get("rejected_identity", 0) == 0
        assert not [k for k in c if k.startswith("rejected_")], c
        assert c.get("decisions_issue", 0) >= 1  # recalibration commands were sent ...
        assert c.get("acks_done", 0) >= 1  # ... and obeyed
        assert sorted(st["robots"]) == [
            "multi-robot-cell.irb_a",
            "multi-robot-cell.irb_b",
            "multi-robot-cell.ur5_a",
            "multi-robot-cell.ur5_b",
        ]
        assert {r["cell"] for r in st["robots"].values()} == {"multi-robot-cell"}
        assert all(r["seq"] == 3 * ITERATIONS - 1 for r in st["robots"].values())
    finally:
        coord.terminate()
        coord.wait(20)


def test_telemetry_without_a_coordinator_warns(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    proc = subprocess.run(
        [
            FLEETCAL,
            "run",
            "quickstart",
            "--episodes",
            "1",
            "--iterations",
            "1",
            "--calibrators",
            "lm",
            "--no-plots",
            "--out",
            str(tmp_path),
            "--telemetry",
            endpoint,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = " ".join((proc.stdout + proc.stderr).split())
    assert proc.returncode == 0, out[-2000:]
    assert re.search(r"warning: no coordinator answered within \d+ s for site 'site'", out), out
    assert time.monotonic() - t0 < 90
