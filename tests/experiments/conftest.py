"""A real local Ray cluster (2 CPUs, no dashboard) for the Ray engine and tune tests, one per
test module and shut down after it; the engine joins it instead of starting its own."""

from __future__ import annotations

import logging

import pytest


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    from fleetcal.experiments.engine import blas_caps

    ray.init(
        address="local",  # never another session's `ray start` cluster
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level=logging.WARNING,
        runtime_env={"env_vars": blas_caps()},
    )
    try:
        yield
    finally:
        ray.shutdown()
