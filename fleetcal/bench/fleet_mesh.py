"""The processes of one sharded-fleet benchmark row: M zenoh routers, N shard coordinators
and the scripted-robot processes, each its own process (its own process group) on 127.0.0.1.

Routers form a star around router 0; shard ``s`` (group ``g<s>``) and its robots connect to
router ``s mod M``, as a site's cells and coordinator would connect to their site router.
Robots run their sessions in client mode, coordinators listen nowhere, so every sample goes
through a router. ``Mesh`` is a context manager: leaving it, normally or by an exception,
SIGKILLs whatever is still running.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil

from fleetcal.bench.fleet import _free_port

SITE = "bench"


class Mesh:
    def __init__(self, workdir: Path, routers: int, shards: int, n_robots: int) -> None:
        self.dir, self.m, self.n = workdir, routers, shards
        self.ports = [_free_port() for _ in range(routers)]
        self.procs: dict[str, subprocess.Popen] = {}
        self.n_robots = n_robots

    def endpoint(self, router: int) -> str:
        return f"tcp/127.0.0.1:{self.ports[router]}"

    def router_of(self, shard: int) -> int:
        return shard % self.m

    def _start(self, name: str, argv: list[str]) -> None:
        with open(self.dir / f"{name}.log", "w") as log:
            self.procs[name] = subprocess.Popen(
                argv, stdout=log, stderr=log, start_new_session=True, cwd=self.dir
            )

    def _wait_log(self, name: str, text: str, timeout_s: float = 60.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in (self.dir / f"{name}.log").read_text():
                return
            if self.procs[name].poll() is not None:
                break
            time.sleep(0.05)
        tail = (self.dir / f"{name}.log").read_text()[-400:]
        raise RuntimeError(f"{name} did not start: {tail}")

    def start_infrastructure(self) -> None:
        py = [sys.executable, "-m"]
        for r in range(self.m):
            argv = [*py, "fleetcal.cli.router", "router", "--listen", self.endpoint(r)]
            if r:
                argv += ["--connect", self.endpoint(0)]
            self._start(f"router{r}", argv)
        for r in range(self.m):
            self._wait_log(f"router{r}", "router started")
        for s in range(self.n):
            cfg = self.dir / f"shard{s}.json"
            cfg.write_text(
                json.dumps(
                    {
                        "site": SITE,
                        "group": f"g{s}",
                        "listen": [],
                        "connect": [self.endpoint(self.router_of(s))],
                        "db": str(self.dir / f"shard{s}.db"),
                        "http_port": 0,
                        "scheduler": {"k_per_cell": 2},
                        "stale_after_s": 5.0,
                        "budget": {"fleet_size": max(self.n_robots, 1)},
                        # the whole fleet enrols at once, not at the default 500 a second
                        "admission": {
                            "max_robots": max(10_000, self.n_robots),
                            "enrol_per_s": max(500, self.n_robots),
                            "enrol_burst": max(5_000, self.n_robots),
                        },
                    }
                )
            )
            self._start(
                f"shard{s}", [*py, "fleetcal.cli.coordinator", "coordinator", "--config", str(cfg)]
            )
        for s in range(self.n):
            self._wait_log(f"shard{s}", "coordinator started")

    def start_sims(self, specs: dict[str, dict]) -> None:
        for name, spec in specs.items():
            path = self.dir / f"{name}.spec.json"
            path.write_text(json.dumps(spec))
            self._start(name, [sys.executable, "-m", "fleetcal.experiments.simrobot", str(path)])

    def cpu_seconds(self) -> dict[str, float]:
        """user + system CPU seconds of each process so far."""
        out = {}
        for name, p in self.procs.items():
            with contextlib.suppress(psutil.Error):
                t = psutil.Process(p.pid).cpu_times()
                out[name] = t.user + t.system
        return out

    def wait(self, name: str, timeout_s: float) -> int:
        return self.procs[name].wait(timeout_s)

    def stop(self, timeout_s: float = 20.0) -> None:
        """SIGTERM everything (coordinators snapshot their journals), then SIGKILL leftovers."""
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGTERM)
        end = time.monotonic() + timeout_s
        for p in self.procs.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(max(0.1, end - time.monotonic()))
        self.kill()

    def kill(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                with contextlib.suppress(subprocess.TimeoutExpired):
                    p.wait(5)

    def __enter__(self) -> Mesh:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.kill()
