"""Jobs as Ray tasks: on an existing cluster (--address) or on a local one sized to
--workers. The only module of fleetcal that imports Ray; it is loaded only for --engine ray.

Each task (and each Ray Tune trial) gets the driver's BLAS thread caps (engine.blas_caps)
through its runtime_env: one thread per worker, as the cores are already shared out. A task's
own exception (a ConfigError, say) reaches the caller unwrapped, as from the process pool.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import ray
from ray.exceptions import RayTaskError

from fleetcal.cells.errors import ConfigError
from fleetcal.experiments.engine import blas_caps, check_address


class _TokenNoticeFilter(logging.Filter):
    """Drops Ray's notice that a new local cluster uses token authentication, its default: one
    line of stderr on every run that says nothing to do. Its warning that authentication is
    off (a security risk) still prints."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Token authentication is enabled")


_TOKEN_LOGGER = "ray._private.authentication.authentication_token_setup"


class RayEngine:
    def __init__(self, owned: bool) -> None:
        self.owned = owned  # this engine started the cluster connection, so it closes it
        self.runtime_env = {"env_vars": blas_caps()}

    @classmethod
    def connect(cls, address: str | None, workers: int, needed_by: str = "--engine") -> RayEngine:
        """Join `address`, or start a local cluster of `workers` CPUs; reuse a connection
        this process already has (and leave it open). needed_by: the option or command an
        error names."""
        if ray.is_initialized():
            return cls(owned=False)
        if address:
            check_address(address)
        notice = logging.getLogger(_TOKEN_LOGGER)
        if not any(isinstance(f, _TokenNoticeFilter) for f in notice.filters):
            notice.addFilter(_TokenNoticeFilter())
        try:
            ray.init(
                # "local": a new cluster even where `ray start` left one (or a stale record
                # of one in /tmp/ray) that a plain ray.init() would try to join
                address=address or "local",
                num_cpus=None if address else workers,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.WARNING,
                runtime_env={"env_vars": blas_caps()},  # also for Tune's trial actors
            )
        except (ConnectionError, RuntimeError, ValueError, OSError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            if isinstance(exc, OSError) and exc.filename and not isinstance(exc, ConnectionError):
                # a file Ray could not make or read: its session files go under RAY_TMPDIR
                where = "Ray keeps its session files under RAY_TMPDIR, default /tmp/ray"
                first = f"{exc.strerror or exc}: {exc.filename} ({where})"
            if not address:
                raise ConfigError(None, needed_by, f"cannot start a local Ray: {first}") from None
            raise ConfigError(None, "--address", f"cannot join Ray at {address}: {first}") from None
        return cls(owned=True)

    def cpus(self) -> int:
        return int(ray.cluster_resources().get("CPU", 1))

    def imap(
        self, fn: Callable[..., Any], jobs: Sequence[tuple], ordered: bool = False
    ) -> Iterator[tuple[int, Any]]:
        task = ray.remote(num_cpus=1, max_retries=0)(fn).options(runtime_env=self.runtime_env)
        refs = [task.remote(*job) for job in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        finished: set[int] = set()
        try:
            if ordered:
                for i, ref in enumerate(refs):
                    result = _get(ref)
                    finished.add(i)
                    yield i, result
            else:
                pending = list(refs)
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    i = index[done[0]]
                    result = _get(done[0])
                    finished.add(i)
                    yield i, result
        finally:  # stopped early (an error, ^C): the rest would only burn the cluster's CPUs
            for i, ref in enumerate(refs):
                if i not in finished:
                    ray.cancel(ref)

    def close(self) -> None:
        if self.owned:
            ray.shutdown()


def _get(ref: ray.ObjectRef) -> Any:
    try:
        return ray.get(ref)
    except RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, Exception):
            raise cause from None
        raise
