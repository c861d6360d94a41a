"""Process helpers for the fleet's network tests: a coordinator and scripted robots, each in its own
process, talking over zenoh on 127.0.0.1 only, with bounded waits everywhere."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import yaml

_handed_out: set[int] = set()


def _ephemeral_low() -> int:
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _worker_slot() -> tuple[int, int]:
    """This pytest-xdist worker's index and the worker count ((0, 1) outside xdist)."""
    name, count = (
        os.environ.get("PYTEST_XDIST_WORKER", ""),
        os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"),
    )
    index = int(name[2:]) if name.startswith("gw") and name[2:].isdigit() else 0
    return index, max(1, int(count)) if count.isdigit() else 1


def free_port() -> int:
    """A free TCP port on 127.0.0.1 below the kernel's ephemeral range. A port the kernel
    hands out (bind to 0) is free when probed, but the same range serves outgoing
    connections: a router dialling another could take it before the process under test
    binds it ("Address already in use"). Never the same port twice in one test process,
    and never one another test worker may hand out (each takes its own residue)."""
    low = _ephemeral_low()
    index, count = _worker_slot()
    rng = random.Random()
    for _ in range(500) if low > 12000 else ():
        port = rng.randrange(10000, low)
        port -= (port - index) % count
        if port in _handed_out or port < 10000:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        _handed_out.add(port)
        return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:  # a narrow range: the kernel's
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, timeout_s: float, every_s: float = 0.05, what: str = "condition"):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class CoordinatorProc:
    """``fleetcal coordinator`` in a subprocess, JSON logs to a file."""

    def __init__(
        self,
        tmp: Path,
        config: dict,
        port: int | None = None,
        router: bool = False,
        nofile: int | None = None,
    ):
        self.tmp, self.port = tmp, port or free_port()
        self.nofile = nofile  # RLIMIT_NOFILE of the child (soft and hard), None: inherited
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.http_port = free_port()
        self.db = str(tmp / "coordinator.db")
        self.cfg_path = tmp / "coordinator.yaml"
        self.cfg_path.write_text(yaml.safe_dump(config))
        self.site = config.get("site", "site")
        self.router = router
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    def start(self) -> CoordinatorProc:
        self.starts += 1
        self.log = self.tmp / f"coordinator{self.starts}.log"
        cmd = [
            sys.executable,
            "-m",
            "fleetcal.cli.coordinator",
            "coordinator",
            "--config",
            str(self.cfg_path),
            "--listen",
            self.endpoint,
            "--db",
            self.db,
            "--http-port",
            str(self.http_port),
        ] + (["--router"] if self.router else [])
        with open(self.log, "w") as f:
            self.proc = subprocess.Popen(cmd, stderr=f, stdout=f, preexec_fn=self._limits)
        try:  # a loaded machine can take well over 20 s to import and open a TLS listener
            wait_for(
                lambda: "coordinator started" in self.log.read_text() or self.proc.poll(),
                60.0,
                what="coordinator start",
            )
        except AssertionError as exc:
            raise AssertionError(f"{exc}; its log: {self.log.read_text()[-2000:]!r}") from None
        assert self.proc.poll() is None, self.log.read_text()
        return self

    def _limits(self) -> None:
        if self.nofile is not None:
            import resource

            resource.setrlimit(resource.RLIMIT_NOFILE, (self.nofile, self.nofile))

    def logs(self) -> list[dict]:
        out = []
        for line in self.log.read_text().splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                out.append(json.loads(line))
        return out

    def kill(self) -> None:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> int:
        """SIGTERM and wait: a clean shutdown exits 0 and logs 'coordinator stopped'."""
        if self.proc is None or self.proc.poll() is not None:
            return self.proc.returncode if self.proc else 0
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGUSR1)  # stack dump into the log, for the report
            time.sleep(0.5)
            self.proc.kill()
            self.proc.wait(5)
            raise

    def status(self, **auth) -> dict:
        from fleetcal.fleet import keys
        from fleetcal.fleet.transport import Transport, make_config

        with Transport(make_config(listen=[], connect=[self.endpoint], **auth)) as t:
            for _ in range(20):
                replies = t.get(keys.status(self.site), timeout_s=1.0)
                if replies:
                    return json.loads(replies[0])
                time.sleep(0.1)
        raise AssertionError("no status reply")


class SimProc:
    """Scripted robots (fleetcal.experiments.simrobot) in a subprocess."""

    def __init__(self, tmp: Path, name: str, spec: dict):
        self.out = tmp / f"{name}.out.json"
        self.spec_path = tmp / f"{name}.spec.json"
        self.spec_path.write_text(json.dumps({**spec, "out": str(self.out)}))
        self.err = open(tmp / f"{name}.log", "w")  # noqa: SIM115 - closed in result()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "fleetcal.experiments.simrobot", str(self.spec_path)],
            stderr=self.err,
            stdout=self.err,
        )

    def result(self, timeout_s: float = 40.0) -> dict:
        rc = self.proc.wait(timeout_s)
        self.err.close()
        assert rc == 0, Path(self.err.name).read_text()
        return json.loads(self.out.read_text())

    def signal(self, sig: int) -> None:
        os.kill(self.proc.pid, sig)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)
        self.err.close()
