"""Every command docs/sweeps.md shows, run as shown: on a local 2-CPU Ray cluster, and
`--address auto` against a cluster started with the doc's own `ray start` line."""

from __future__ import annotations

import json
import shlex
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fleetcal.cli.main import main

pytestmark = pytest.mark.ray  # its own pytest process in `make test` (Makefile)

DOC = Path(__file__).resolve().parents[2] / "docs" / "sweeps.md"
BIN = Path(sys.executable).parent
CLUSTER_FILE = Path("/tmp/ray/ray_current_cluster")


def _shown(prefix: str) -> list[list[str]]:
    """Lines of the doc's code blocks that start with `prefix`, as argv."""
    fenced, out = False, []
    for line in DOC.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif fenced and line.startswith(prefix):
            out.append(shlex.split(line, comments=True))
    return out


def test_the_doc_shows_every_sweep_command():
    argv = [" ".join(a[:2]) for a in _shown("fleetcal ")]
    assert argv == ["fleetcal run", "fleetcal evaluate", "fleetcal run", "fleetcal tune"]
    assert any("--address" in a for a in _shown("fleetcal "))
    assert len(_shown("ray start")) == 1


def test_local_cluster_commands_run(ray_cluster, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for argv in _shown("fleetcal "):
        if "--address" not in argv:
            assert main(argv[1:]) == 0, argv
    results = json.loads((tmp_path / "runs" / "quickstart" / "results.json").read_text())
    assert results["engine"] == "ray" and len(results["episodes"]) == 4
    assert (tmp_path / "runs" / "suite" / "suite.md").is_file()
    best = json.loads((tmp_path / "runs" / "tune" / "best.json").read_text())
    assert best["scenarios"]["sparse_irb120"]["best"]["kind"] == "iterative_jacobian"


def _forget(ours: str | None) -> None:
    """`ray start` records its cluster in /tmp/ray for `auto`; a stopped head leaves that
    record behind (only `ray stop` removes it, and stops every cluster): remove ours."""
    if ours is not None and CLUSTER_FILE.is_file() and CLUSTER_FILE.read_text() == ours:
        CLUSTER_FILE.unlink()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_address_auto_joins_a_started_cluster(tmp_path):
    """The doc's `ray start` line in the foreground (--block; on 127.0.0.1, a free port, no
    dashboard), so the test stops exactly the cluster it started by ending that process."""
    (start,) = _shown("ray start")
    extra = ["--block", "--port", str(_free_port()), "--include-dashboard=false"]
    extra += ["--node-ip-address", "127.0.0.1"]
    before = CLUSTER_FILE.read_text() if CLUSTER_FILE.is_file() else None
    head = subprocess.Popen(
        [str(BIN / "ray"), *start[1:], *extra],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ours = None
    try:
        deadline = time.monotonic() + 120
        while ours is None:  # `auto` must find this head, not a record someone left behind
            assert head.poll() is None and time.monotonic() < deadline, "ray start failed"
            now = CLUSTER_FILE.read_text() if CLUSTER_FILE.is_file() else None
            ours = now if now not in (None, before) else None
            time.sleep(0.5)
        (run,) = [a for a in _shown("fleetcal ") if "--address" in a]
        proc = subprocess.run(
            [str(BIN / "fleetcal"), *run[1:], "--no-plots"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=240,
        )
        assert proc.returncode == 0, proc.stderr
        results = json.loads((tmp_path / "runs" / "quickstart" / "results.json").read_text())
        assert results["engine"] == "ray" and len(results["episodes"]) == 4
    finally:
        head.terminate()
        head.wait(timeout=60)
        _forget(ours)
