"""Where a sweep's jobs run: in this process, on a local process pool, or as Ray tasks.

Every job is a pure function of its arguments (scenario, calibrator, episode seed), so the
engine changes the wall time of a sweep, never its numbers. Ray is imported only when the
Ray engine is opened (experiments/ray_engine.py), so the local engine needs no Ray install.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

from fleetcal.cells.errors import ConfigError

ENGINES = ("local", "ray")
RAY_EXTRA = "pip install 'fleetcal[ray]'"
# Threads per BLAS in each worker: one LM episode costs ~8 s of CPU with the default thread
# pools on a 2-core machine and ~1.2 s with one thread, and workers already fill the cores.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class EngineSpec:
    """`kind` local or ray; `workers` processes (local) or the CPUs of a local Ray cluster;
    `address` an existing Ray cluster (then its size decides and `workers` is unused)."""

    kind: str = "local"
    workers: int = 1
    address: str | None = None


class Engine(Protocol):
    def imap(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], ordered: bool = False
    ) -> Iterator[tuple[int, Any]]:
        """(job index, fn(*job)) for every job: in job order if `ordered`, else as they end."""
        ...


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int) -> None:
    """A pool worker's initializer: on Linux the kernel ends the worker when the process
    that started it dies (SIGKILL, SIGTERM, a closed terminal), instead of the worker running
    its jobs on, reparented to init, holding the caller's pipes open."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent died before the request took hold
        os._exit(1)


_POOL_VARIABLE = {"openblas": "OPENBLAS_NUM_THREADS", "mkl": "MKL_NUM_THREADS",
                  "openmp": "OMP_NUM_THREADS"}  # fmt: skip


def pool_limits() -> dict[str, int]:
    """Threads for each BLAS and OpenMP pool loaded in this process, by file: what its
    variable says, one where it is unset (blas_caps: what a run's identity records and what a
    Ray task starts with). Why: the numbers depend on the thread count in their last bits,
    so every process of a run uses the counts its identity names, and the workers fill the
    cores already: on a 2-core machine two workers and a driver with the default pools of
    two spinning threads made `fleetcal run quickstart --workers 2` 8.2 s of episodes
    against 2.0 s."""
    from threadpoolctl import threadpool_info

    caps = blas_caps()
    out = {}
    for lib in threadpool_info():
        name = _POOL_VARIABLE.get(lib.get("internal_api", ""))
        count = caps.get(name, "") if name else ""
        if count.isdigit() and int(count) >= 1:
            out[lib["filepath"]] = int(count)
    return out


def size_worker_pools() -> None:
    """A pool worker's BLAS and OpenMP pools at pool_limits(): the libraries loaded already
    are told (threadpoolctl), those a job loads later read the variables (blas_caps)."""
    from threadpoolctl import threadpool_limits

    limits = pool_limits()
    os.environ.update(blas_caps())
    threadpool_limits(limits)


def sized_pools() -> AbstractContextManager:
    """This process's pools at pool_limits() while a run's jobs go: in-process jobs compute
    with the counts the workers use (the CLI's modules set OPENBLAS_NUM_THREADS after NumPy
    started its pool, so the variable alone does not size it), and a driver's idle thread
    does not spin on the cores its workers need."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(pool_limits())


def start_worker(parent_pid: int) -> None:
    """The local pool's initializer: die_with_parent, then size_worker_pools."""
    die_with_parent(parent_pid)
    size_worker_pools()


class LocalEngine:
    """This process when workers <= 1 (no pickling, easiest to debug), else a process pool."""

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def imap(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], ordered: bool = False
    ) -> Iterator[tuple[int, Any]]:
        if self.workers <= 1:
            with sized_pools():
                for i, job in enumerate(jobs):
                    yield i, fn(*job)
            return
        # Never more processes than jobs: each one costs a fork and a model compile.
        workers = max(1, min(self.workers, len(jobs)))
        with (
            sized_pools(),
            ProcessPoolExecutor(workers, initializer=start_worker, initargs=(os.getpid(),)) as pool,
        ):
            futs = [pool.submit(fn, *job) for job in jobs]
            try:
                if ordered:
                    for i, f in enumerate(futs):
                        yield i, f.result()
                else:
                    index = {f: i for i, f in enumerate(futs)}
                    for f in as_completed(futs):
                        yield index[f], f.result()
            finally:
                for f in futs:
                    f.cancel()


def blas_caps() -> dict[str, str]:
    """The driver's BLAS thread settings, one thread where unset: workers given the same
    values as a local run compute the same bits."""
    return {k: os.environ.get(k, "1") for k in BLAS_THREAD_VARS}


def check_ray_installed(needed_by: str = "--engine") -> None:
    """One-line ConfigError (exit 2) naming what needs Ray (an option, or a command that
    always runs on it) and the extra, when Ray is missing."""
    try:
        import ray  # noqa: F401
    except ImportError:
        raise ConfigError(
            None, needed_by, f"ray is not installed; install the extra: {RAY_EXTRA}"
        ) from None


def check_address(address: str) -> None:
    """Ray waits minutes on an address where nothing listens: find that out in seconds
    (`auto`, the cluster this machine runs, is left to Ray)."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(
            None, "--address", f"expected auto, HOST:PORT or ray://HOST:PORT, got '{address}'"
        )
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as exc:
        raise ConfigError(
            None, "--address", f"no Ray cluster answers at {hostport} ({exc.strerror or exc})"
        ) from None


@contextmanager
def open_engine(spec: EngineSpec) -> Iterator[Engine]:
    """The engine of `spec`; a Ray cluster this opens is shut down on exit."""
    if spec.kind == "local":
        yield LocalEngine(spec.workers)
        return
    if spec.kind != "ray":
        raise ConfigError(None, "--engine", f"expected one of {list(ENGINES)}, got '{spec.kind}'")
    check_ray_installed()
    from fleetcal.experiments.ray_engine import RayEngine

    engine = RayEngine.connect(spec.address, spec.workers)
    try:
        yield engine
    finally:
        engine.close()
