"""A router or coordinator whose --connect reaches nothing says so once, instead of running
dark; `fleetcal status` waits its whole timeout for a coordinator before it says none came."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from fleet_procs import free_port

pytestmark = [pytest.mark.network, pytest.mark.timeout(120)]
FLEETCAL = [sys.executable, "-m", "fleetcal"]
SAYS = "no session reached at tcp/127.0.0.1:{port} after 3 s"


def _start(argv: list[str], log: Path) -> subprocess.Popen:
    with open(log, "w") as f:
        return subprocess.Popen([*FLEETCAL, *argv], stdout=f, stderr=subprocess.STDOUT)


def _wait_for(log: Path, text: str, proc: subprocess.Popen, timeout_s: float = 20.0) -> str:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got = log.read_text()
        if text in got:
            return got
        assert proc.poll() is None, got
        time.sleep(0.1)
    raise AssertionError(f"{text!r} not in {log.read_text()!r}")


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    proc.wait(15)


def test_a_router_that_reaches_nothing_warns_and_status_waits_its_timeout(tmp_path):
    port, dark = free_port(), free_port()
    log = tmp_path / "router.log"
    router = _start(
        ["router", "--listen", f"tcp/127.0.0.1:{port}", "--connect", f"tcp/127.0.0.1:{dark}"], log
    )
    try:
        text = _wait_for(log, SAYS.format(port=dark), router)
        assert text.count("no session reached") == 1 and '"level": "warning"' in text
        t0 = time.monotonic()
        proc = subprocess.run(
            [*FLEETCAL, "status", "--connect", f"tcp/127.0.0.1:{port}", "--timeout-s", "2"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        waited = time.monotonic() - t0
        assert proc.returncode == 1 and "no coordinator answered" in proc.stderr, proc.stderr
        assert waited >= 1.8, waited  # it asked again until the end, not once
    finally:
        _stop(router)


def test_a_coordinator_that_reaches_nothing_warns(tmp_path):
    dark = free_port()
    log = tmp_path / "coordinator.log"
    argv = ["coordinator", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    argv += ["--connect", f"tcp/127.0.0.1:{dark}", "--db", str(tmp_path / "c.db")]
    coordinator = _start([*argv, "--http-port", "0"], log)
    try:
        text = _wait_for(log, SAYS.format(port=dark), coordinator)
        assert text.count("no session reached") == 1
    finally:
        _stop(coordinator)


def test_a_reached_router_gives_no_warning(tmp_path):
    port = free_port()
    first = _start(["router", "--listen", f"tcp/127.0.0.1:{port}"], tmp_path / "a.log")
    log = tmp_path / "b.log"
    argv = ["router", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    second = _start([*argv, "--connect", f"tcp/127.0.0.1:{port}"], log)
    try:
        _wait_for(log, "router started", second)
        time.sleep(4.0)  # past the check
        assert "no session reached" not in log.read_text()
    finally:
        _stop(second)
        _stop(first)
