"""Strangers on the HTTP port: idle half-sent connections under a 1024-fd limit, and a burst of
concurrent scrapes. The daemon must stay up and keep serving /metrics."""

from __future__ import annotations

import contextlib
import os
import resource
import socket
import threading
import time
import urllib.error
import urllib.request

import pytest
from fleet_procs import wait_for

pytestmark = [pytest.mark.network, pytest.mark.timeout(120)]

N_IDLE = 1000


def _get(port: int, path: str, timeout_s: float = 5.0) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=timeout_s) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def _open_fds(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def _raise_own_fd_limit(need: int) -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < need:
        if hard != resource.RLIM_INFINITY and hard < need:
            pytest.skip(f"this process may open only {hard} files, the test needs {need}")
        resource.setrlimit(resource.RLIMIT_NOFILE, (need, hard))


def test_thousand_idle_half_sent_connections_under_1024_fds(coordinator):
    _raise_own_fd_limit(N_IDLE + 512)
    coord = coordinator({"site": "fd"}, nofile=1024)
    port, pid = coord.http_port, coord.proc.pid
    assert _get(port, "/metrics")[0] == 200
    held: list[socket.socket] = []
    peak = 0
    try:
        for _ in range(N_IDLE):
            s = socket.create_connection(("127.0.0.1", port), timeout=10)
            with contextlib.suppress(OSError):  # a refused one may already be closed
                s.sendall(b"GET / HTTP/1.1\r\nX: ")
            held.append(s)
            if len(held) % 100 == 0:
                peak = max(peak, _open_fds(pid))
        assert coord.proc.poll() is None, coord.log.read_text()[-2000:]
        # idle ones time out and over-cap ones were refused: scrapes work while all are held
        wait_for(lambda: _get(port, "/metrics")[0] == 200, 30, 0.5, "/metrics while held")
        peak = max(peak, _open_fds(pid))
        time.sleep(1.0)
        assert coord.proc.poll() is None
    finally:
        for s in held:
            s.close()
    status, body = _get(port, "/metrics")
    assert status == 200 and b"fleetcal_robots_known" in body
    assert _get(port, "/healthz")[0] == 200
    assert coord.proc.poll() is None
    assert peak < 400, f"coordinator held {peak} fds: the connection cap did not hold"
    assert coord.stop() == 0


def test_burst_of_concurrent_scrapes_completes(coordinator):
    coord = coordinator({"site": "burst"})
    port = coord.http_port
    codes: list[int] = []
    lock = threading.Lock()

    def scrape() -> None:
        try:
            code = _get(port, "/metrics", timeout_s=20)[0]
        except OSError:
            code = -1
        with lock:
            codes.append(code)

    threads = [threading.Thread(target=scrape) for _ in range(300)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    # every connection gets an answer (200, or 503 when the cap was reached), none hangs
    assert len(codes) == 300 and -1 not in codes, sorted(set(codes))
    assert codes.count(200) >= 150, f"{codes.count(200)} of 300 scrapes served"
    assert coord.proc.poll() is None
    assert coord.stop() == 0
