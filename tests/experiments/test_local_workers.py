"""Local pool workers (and the driver while they run) size their BLAS pools as the BLAS
variables say, one thread where none is set: two workers and a driver of two spinning BLAS
threads each on a 2-core machine ran a quickstart 3-4x slower than one worker."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

CHILD = """
import json, os, sys
from fleetcal.experiments.engine import LocalEngine

def pools(_):
    import numpy  # noqa: F401  (its BLAS is loaded in the parent already)
    from threadpoolctl import threadpool_info
    blas = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    return blas, os.environ.get("OPENBLAS_NUM_THREADS")

if __name__ == "__main__":
    import numpy  # noqa: F401
    if sys.argv[1:] == ["late"]:  # as the CLI's modules do, after NumPy started its pool
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    print(json.dumps([r for _, r in LocalEngine(2).imap(pools, [(0,), (1,)], ordered=True)]))
"""


def _worker_pools(tmp_path, *args: str, **env: str) -> list:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    clean = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS",
             "OMP_NUM_THREADS", "MKL_NUM_THREADS")}  # fmt: skip
    out = subprocess.run(
        [sys.executable, str(script), *args], env={**clean, **env}, capture_output=True, text=True,
        timeout=120, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(os.cpu_count() == 1, reason="one core: BLAS starts with one thread anyway")
@pytest.mark.parametrize("late", [False, True], ids=["unset", "set-after-numpy"])
def test_workers_take_one_blas_thread_where_the_user_set_none(tmp_path, late: bool) -> None:
    for blas, variable in _worker_pools(tmp_path, *(["late"] if late else [])):
        assert blas and set(blas) == {1}
        assert variable == "1"  # what libraries a job loads later read


def test_the_users_own_thread_setting_is_kept(tmp_path) -> None:
    for blas, variable in _worker_pools(tmp_path, OPENBLAS_NUM_THREADS="2"):
        assert variable == "2"
        assert blas and set(blas) == {min(2, os.cpu_count() or 2)}


def test_one_worker_and_two_compute_the_same_bits() -> None:
    """The driver computing in-process sizes its pools as the workers do: the numbers
    depend on the BLAS thread count in their last bits (4.5e-14 mm on a quickstart trace)."""
    from fleetcal.experiments.runner import RunRequest, run_scenario

    def episodes(workers: int) -> list:
        req = RunRequest("quickstart", 2, 40, calibrators=["lm", "ekf"], workers=workers)
        doc = run_scenario(req)
        return [(e["calibrator"], [(r["trace_mm"], r["final_x"]) for r in e["robots"]])
                for e in doc["episodes"]]  # fmt: skip

    assert episodes(1) == episodes(2)
