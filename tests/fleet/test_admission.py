"""Admission of robot ids, batched journal commits, bounded status pages and the loopback-only
unauthenticated mode: what 100 000 fresh robot ids can make the coordinator do."""

from __future__ import annotations

import json
import time
import urllib.error
import urllib.request

import pytest
from pydantic import ValidationError

from fleetcal.fleet.codec import Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.core import FleetCore
from fleetcal.fleet.http_status import StatusServer
from fleetcal.fleet.store import Journal


def rec(robot, seq=0, err=1e-4, cell="c1", payload=0.0):
    return Telemetry(
        robot_id=robot,
        sim_time_s=seq * 0.1,
        seq=seq,
        error_ewma_m=err,
        residual_rms_m=err,
        temperature_k=295.0,
        payload_kg=payload,
        state="producing",
        time_since_calibration_s=seq * 0.1,
        cell=cell,
    )


def make(tmp_path, **cfg) -> FleetCore:
    c = CoordinatorConfig(db=str(tmp_path / "j.db"), **cfg)
    return FleetCore(c, Journal(c.db))


def test_declared_fleet_admits_only_its_robots_in_their_cells(tmp_path):
    core = make(tmp_path, fleet={"c1": ["r1", "r2"], "c2": ["r9"]})
    core.ingest(rec("r1"), 0.0)
    core.ingest(rec("x" * 64), 0.0)  # a stranger's fresh id
    core.ingest(rec("r9", cell="evil"), 0.0)  # squatting a declared id from another cell
    core.ingest(rec("r9", cell="c2"), 0.1)  # the real r9 is still welcome
    core.tick(0.2)
    assert set(core.views) == {"r1", "r9"}
    assert core.counters["rejected_admission_unknown"] == 1
    assert core.counters["rejected_identity"] == 1
    assert set(core.scheduler.robots) == {"r1", "r9"}  # nothing journaled for strangers
    unknown = [r for r in core.reports if r[0] == "admission_unknown"]
    assert unknown and "is not in the declared fleet" in unknown[0][2]  # the log says why


def test_enrolment_is_capped_and_rate_limited_and_journaled_in_batches(tmp_path):
    core = make(tmp_path, admission={"max_robots": 1000, "enrol_per_s": 100, "enrol_burst": 200})
    t0 = time.perf_counter()
    for i in range(100_000):
        core.ingest(rec(f"{i:064d}"), 1.0 + i * 1e-4)  # 100 000 ids in 10 s
    core.tick(11.0)
    elapsed = time.perf_counter() - t0
    known = len(core.views)
    print(
        f"100000 fresh ids: admitted {known}, journal rows {core.journal.journal_length()}, "
        f"commits {core.counters['journal_commits']}, reports {len(core.reports)}, "
        f"{elapsed:.1f} s"
    )
    assert known <= 200 + 100 * 10 + 1 and known <= 1000
    assert core.counters["rejected_admission_cap"] + core.counters["rejected_admission_rate"] == (
        100_000 - known
    )
    assert core.counters["journal_commits"] <= 2  # one commit for every online event of a step
    assert core.journal.journal_length() == known
    assert len(core.reports) <= 3  # one report per reason, not one per id
    assert elapsed < 30.0


def test_status_page_is_bounded(tmp_path):
    from fleetcal.fleet.daemon import STATUS_PAGE, Coordinator

    c = Coordinator(
        CoordinatorConfig(db=str(tmp_path / "c.db"), http_port=0, admission={"max_robots": 2000})
    )
    for i in range(1500):
        c.core.ingest(rec(f"r{i:05d}"), 0.0)
    c.core.tick(0.0)
    c._refresh(0.0)
    assert len(c._status["robots"]) == STATUS_PAGE and c._status["robots_total"] == 1500
    page = json.loads(c._status_query("offset=1400;limit=500"))
    assert next(iter(page["robots"])) == "r01400" and len(page["robots"]) == 100
    assert len(json.loads(c._status_query("limit=99999"))["robots"]) == STATUS_PAGE
    assert c._status_query("robots=0") == c._summary_json  # what fleetcal status gathers
    assert json.loads(c._status_query("limit=0"))["ok"] is False
    # the HTTP status pages the same way (?offset=N&limit=M)
    server = StatusServer(
        0, lambda: c._status, lambda: "", get_status_page=c._status_query
    )  # fmt: skip
    server.start()
    try:
        url = f"http://127.0.0.1:{server.port}/status.json"
        with urllib.request.urlopen(url + "?offset=1400&limit=500", timeout=5) as r:
            page = json.loads(r.read())
        assert next(iter(page["robots"])) == "r01400" and len(page["robots"]) == 100
        assert page["page"] == {"offset": 1400, "limit": 500}
        with urllib.request.urlopen(url, timeout=5) as r:
            assert len(json.loads(r.read())["robots"]) == STATUS_PAGE
        with pytest.raises(urllib.error.HTTPError) as refused:  # a page it cannot serve
            urllib.request.urlopen(url + "?offset=abc", timeout=5)
        assert refused.value.code == 400
        assert "whole numbers" in json.loads(refused.value.read())["error"]
    finally:
        server.stop()
    c.journal.close()


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7447", "tcp/192.168.1.5:7447", "tls/[::]:7447"])
def test_unauthenticated_mode_refuses_non_loopback_endpoints(tmp_path, endpoint):
    with pytest.raises(ValidationError, match="not loopback"):
        CoordinatorConfig(listen=[endpoint])
    dictionary = tmp_path / "creds.txt"
    dictionary.write_text("r1:secret\n")
    ok = CoordinatorConfig(listen=[endpoint], auth={"dictionary_file": str(dictionary)})
    assert ok.authenticated
    for local in ("tcp/127.0.0.1:7447", "tcp/localhost:1", "tcp/[::1]:7447"):
        assert not CoordinatorConfig(listen=[local]).authenticated


def test_one_message_enrols_a_bounded_number_of_ids(tmp_path):
    core = make(tmp_path, admission={"enrol_per_message": 64})
    assert not core.ingest_many([rec(f"s{i:05d}") for i in range(4096)], 1.0)
    assert len(core.views) == 64
    assert core.counters["rejected_admission_rate"] == 4096 - 64
    core.ingest_many([rec("real")], 1.1)  # the next message enrols again
    assert "real" in core.views


def test_a_large_cell_enrols_in_its_first_batch_under_the_default_cap(tmp_path):
    core = make(tmp_path)
    cell = [rec(f"big-r{i:04d}", cell="big") for i in range(1000)]
    core.ingest_many(cell, 1.0)
    assert len(core.views) == 1000 and core.counters["rejected_admission_rate"] == 0
    forged = [rec(f"s{i:05d}", cell="c9") for i in range(4096)]  # a full batch of invented ids
    core.ingest_many(forged, 2.0)
    assert len(core.views) == 1000 + 1024
    assert core.counters["rejected_admission_rate"] == 4096 - 1024


def test_strangers_silent_past_the_ttl_make_room_at_the_cap(tmp_path):
    adm = {"max_robots": 20, "evict_after_s": 30.0, "evict_max_records": 5}
    core = make(tmp_path, admission=adm)
    for i in range(10):  # real robots, long-lived
        for s in range(6):
            core.ingest(rec(f"real{i}", s), s * 0.1)
    core.ingest(rec("busy", 0, err=0.9e-3), 0.0)  # a command in flight: never evicted
    core.tick(0.0)
    for i in range(9):
        core.ingest(rec(f"bogus{i}"), 1.0)
    core.ingest(rec("late"), 2.0)
    assert "late" not in core.views and core.counters["rejected_admission_cap"] == 1
    core.ingest(rec("late"), 40.0)  # the strangers have been silent for 39 s
    assert "late" in core.views and core.counters["robots_evicted"] == 1
    for i in range(9):
        core.ingest(rec(f"new{i}"), 41.0 + i)
    assert core.counters["robots_evicted"] == 9
    assert {f"real{i}" for i in range(10)} | {"busy"} <= set(core.views)
    assert not any(r.startswith("bogus") for r in core.views)
    core.flush()
    core.journal.close()
    again = make(tmp_path, admission=adm)  # evictions are journaled: gone after a restart
    again.restore(50.0)
    assert not any(r.startswith("bogus") for r in again.views) and "late" in again.views


def test_restored_strangers_do_not_hold_the_cap_for_good(tmp_path):
    adm = {"max_robots": 5, "evict_after_s": 30.0}
    core = make(tmp_path, admission=adm)
    for i in range(5):
        core.ingest(rec(f"bogus{i}"), 0.0)
    core.flush()
    core.journal.close()
    again = make(tmp_path, admission=adm)
    again.restore(100.0)
    again.ingest(rec("real"), 101.0)
    assert "real" not in again.views  # just restarted: the others may reconnect yet
    again.ingest(rec("real"), 131.0)
    assert "real" in again.views and len(again.views) == 5
