"""FleetCore without a network: identity binding, journaling and crash recovery."""

from fleetcal.fleet.codec import Ack, Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.core import FleetCore
from fleetcal.fleet.store import Journal


def rec(robot, seq, err, cell="c1", state="producing"):
    return Telemetry(
        robot_id=robot,
        sim_time_s=seq * 0.1,
        seq=seq,
        error_ewma_m=err,
        residual_rms_m=err,
        temperature_k=295.0,
        payload_kg=0.0,
        state=state,
        time_since_calibration_s=seq * 0.1,
        cell=cell,
    )


def test_drift_past_limit_issues_one_command(tmp_path):
    cfg = CoordinatorConfig(db=str(tmp_path / "j.db"))
    core = FleetCore(cfg, Journal(cfg.db))
    assert not core.ingest(rec("r1", 0, 1e-4), 0.0)
    assert core.ingest(rec("r1", 1, 0.8e-3), 0.1)
    (cmd,) = core.tick(0.1)
    assert (cmd.cmd_id, cmd.action, cmd.reason) == ("r1-1", "recalibrate", "limit")
    assert core.ingest(rec("r1", 2, 0.8e-3), 0.2) is False  # in flight: charts paused
    assert core.tick(0.2) == []
    core.on_ack(Ack("r1-1", "r1", "accepted"), 0.3)
    core.on_ack(Ack("r1-1", "r1", "done"), 0.4)
    assert core.scheduler.robots["r1"].calibrations == 1
    rows = core.journal.commands()
    assert [(r["cmd_id"], r["status"]) for r in rows] == [("r1-1", "done")]


def test_identity_binding_and_sequence_accounting(tmp_path):
    cfg = CoordinatorConfig(db=str(tmp_path / "j.db"))
    core = FleetCore(cfg, Journal(cfg.db))
    core.ingest(rec("r1", 0, 1e-4), 0.0)
    core.ingest(rec("r1", 1, 1e-4, cell="c2"), 0.1)  # same id claimed in another cell
    assert core.counters["rejected_identity"] == 1
    core.ingest(rec("r1", 5, 1e-4), 0.2)
    assert core.counters["records_missing"] == 4


def test_watchdog_marks_stale_robot_offline(tmp_path):
    cfg = CoordinatorConfig(db=str(tmp_path / "j.db"), stale_after_s=1.0)
    core = FleetCore(cfg, Journal(cfg.db))
    core.ingest(rec("r1", 0, 0.9e-3), 0.0)
    core.tick(0.0)
    assert core.scheduler.calibrating() == {"r1": "c1"}
    assert core.watchdog(2.0) == ["r1"]
    assert core.scheduler.calibrating() == {}  # slot freed
    assert core.status(2.0)["robots"]["r1"]["state"] == "offline"


def test_restart_restores_same_state(tmp_path):
    db = str(tmp_path / "j.db")
    cfg = CoordinatorConfig(db=db, scheduler={"k_per_cell": 1})
    core = FleetCore(cfg, Journal(db))
    for i, r in enumerate(["a", "b", "c"]):
        core.ingest(rec(r, 0, 1e-4), 0.0)
        core.ingest(rec(r, 1, (6 + i) * 1e-4), 0.1)
    cmds = core.tick(0.2)
    assert [c.robot_id for c in cmds] == ["c"]
    core.on_ack(Ack("c-1", "c", "accepted"), 0.3)
    core.compact()  # a snapshot, then more journal after it
    core.on_ack(Ack("c-1", "c", "done"), 0.4)
    (cmd,) = core.tick(0.5)
    before = core.scheduler.snapshot()
    core.journal.close()  # "crash": nothing else is flushed

    core2 = FleetCore(cfg, Journal(db))
    core2.restore(1.0)
    after = core2.scheduler.snapshot()
    for inf in after["inflight"].values():  # resync only holds in-flight work
        assert inf["held"]
        inf["held"] = False
    assert after == before
    assert core2.tick(5.0) == []  # held: no re-send (and no attempt burnt) before it is back
    core2.on_liveliness(cmd.robot_id, True, 5.1, cell="c1")
    resent = core2.tick(5.2)
    assert [(c.cmd_id, c.attempt) for c in resent] == [(cmd.cmd_id, 2)]
    ids = [r["cmd_id"] for r in core2.journal.commands()]
    assert len(ids) == len(set(ids)) == 2
