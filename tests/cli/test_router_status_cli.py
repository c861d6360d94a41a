"""`fleetcal router` and `fleetcal status` fail in one line with a non-zero exit."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import pytest

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=60)


@pytest.mark.network
def test_status_with_nothing_listening_is_one_line_exit_1():
    out = _run("status", "--connect", f"tcp/127.0.0.1:{_free_port()}", "--timeout-s", "1")
    assert out.returncode == 1
    assert out.stdout == ""
    assert len(out.stderr.strip().splitlines()) == 1
    assert out.stderr.startswith("error: cannot reach tcp/127.0.0.1:")
    assert "nothing accepted a connection within 1 s" in out.stderr
    assert "Single(" not in out.stderr  # zenoh's own wording stays out


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["router", "--listen", "tcp/10.1.2.3:7447"], "--listen"),
        (["router", "--listen", "tcp/127.0.0.1"], "--listen"),
        (["router", "--listen", "tcp/127.0.0.1:7447", "--max-sessions", "0"], "--max-sessions"),
        (["status", "--connect", "nonsense"], "--connect"),
        (["status", "--connect", "tcp/127.0.0.1:7447", "--timeout-s", "0"], "--timeout-s"),
    ],
)
def test_bad_options_are_one_line_exit_2(argv, field):
    out = _run(*argv)
    assert out.returncode == 2, out
    assert len(out.stderr.strip().splitlines()) == 1
    assert out.stderr.startswith(f"error: {field}")


@pytest.mark.network
def test_router_port_taken_is_one_line_exit_2():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        out = _run("router", "--listen", f"tcp/127.0.0.1:{s.getsockname()[1]}")
    assert out.returncode == 2
    assert "address already in use" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
