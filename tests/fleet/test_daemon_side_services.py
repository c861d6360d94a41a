"""The daemon's loop outlives any failing side service (a gauge read at fd exhaustion, the
status snapshot, the journal snapshot): it counts the failure, logs it once per interval and
goes on serving."""

from __future__ import annotations

import errno
import logging

import pytest
from fleet_procs import free_port

from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.daemon import Coordinator

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]


def _no_fds():
    """What a gauge read (once psutil's) raises when the process has no file descriptor left."""
    raise OSError(errno.EMFILE, "Too many open files")


def test_loop_survives_failing_side_services(tmp_path, caplog):
    cfg = CoordinatorConfig(
        site="side",
        listen=[f"tcp/127.0.0.1:{free_port()}"],
        db=str(tmp_path / "c.db"),
        http_port=0,
        snapshot_every_s=0.01,
        log_interval_s=60.0,
    )
    log = logging.getLogger("fleetcal.test.side")
    coord = Coordinator(cfg, log=log)
    coord.start()
    coord.journal.journal_length = _no_fds
    try:
        broken = coord.core.compact

        def compact_fails():
            raise OSError(errno.ENOSPC, "No space left on device")

        coord.core.compact = compact_fails
        with caplog.at_level(logging.INFO, logger="fleetcal.test.side"):
            for _ in range(200):
                coord._last_status = 0.0  # force a status refresh every step
                coord.step(0.001)
        c = coord.core.counters
        assert c["side_errors_status"] >= 100 and c["side_errors_snapshot"] >= 1
        failed = [r for r in caplog.records if r.getMessage().endswith("failed")]
        assert sorted(r.getMessage() for r in failed) == ["snapshot failed", "status failed"]
        coord.core.compact = broken
    finally:
        coord.close()
