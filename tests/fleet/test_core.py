"""FleetCore without a network: identity binding, journaling and crash recovery."""

import json
import sqlite3
from dataclasses import replace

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


def test_a_restored_robot_reports_no_value_it_has_not_sent_since(tmp_path):
    """Telemetry is not journaled: after a restart a robot's error, seq and last record are
    unknown (null) until it speaks, not 0, which read as a calibrated robot and cleared the
    error gauge behind an over-the-limit alert."""
    db = str(tmp_path / "j.db")
    cfg = CoordinatorConfig(db=db)
    core = FleetCore(cfg, Journal(db))
    core.ingest(rec("r1", 0, 2.1e-3), 0.0)
    core.tick(0.0)
    assert core.status(0.0)["robots"]["r1"]["error_mm"] == 2.1
    core.journal.close()

    core2 = FleetCore(cfg, Journal(db))
    core2.restore(30.0)
    row = core2.status(31.0)["robots"]["r1"]
    assert (row["error_mm"], row["seq"], row["last_seen_s"]) == (None, None, None)
    core2.on_liveliness("r1", True, 31.5, cell="c1")  # its token is back: still no record
    row = core2.status(32.0)["robots"]["r1"]
    assert (row["error_mm"], row["seq"], row["last_seen_s"]) == (None, None, None)
    core2.ingest(rec("r1", 7, 1.5e-3), 32.0)
    row = core2.status(32.5)["robots"]["r1"]
    assert (row["error_mm"], row["seq"], row["last_seen_s"]) == (1.5, 7, 0.5)


def _core(tmp_path, **cfg) -> FleetCore:
    c = CoordinatorConfig(db=str(tmp_path / "j.db"), **cfg)
    return FleetCore(c, Journal(c.db))


def test_duplicate_and_late_records_are_counted_not_applied(tmp_path):
    core = _core(tmp_path)
    for i in range(10):
        core.ingest(rec("r1", i, 1e-4), i * 0.1)
    for _ in range(3):
        assert not core.ingest(rec("r1", 5, 1e-4), 1.0)
    assert not core.ingest(rec("r1", 2, 0.9e-3), 1.1)  # late, and over the limit
    assert core.tick(1.2) == []  # no recalibration from a stale record
    assert core.counters["records_ingested"] == 10
    assert core.counters["rejected_stale"] == 4
    row = core.status(1.2)["robots"]["r1"]
    assert (row["seq"], row["error_mm"]) == (9, 0.1)
    assert core.ingest(rec("r1", 10, 0.9e-3), 1.3)  # the next fresh record is applied


def test_robot_restart_starts_its_seq_and_clock_again(tmp_path):
    core = _core(tmp_path)
    for i in range(50):
        core.ingest(rec("r1", i, 1e-4), i * 0.1)
    assert core.ingest(rec("r1", 0, 0.9e-3), 5.1)  # a new session: seq 0, sim time 0
    assert core.counters["robot_restarts"] == 1
    assert core.status(5.1)["robots"]["r1"]["seq"] == 0
    core.on_liveliness("r1", False, 5.2, cell="c1")
    core.ingest(rec("r1", 3, 1e-4), 5.3)  # back after a silence, seq above the last: no restart
    assert core.counters["robot_restarts"] == 1
    core.on_liveliness("r1", False, 5.4, cell="c1")  # down again; its new seq 0 gets lost
    core.ingest(rec("r1", 1, 1e-4), 5.5)  # a lower seq from a robot that was offline: restart
    assert core.counters["robot_restarts"] == 2
    assert core.status(5.5)["robots"]["r1"]["seq"] == 1
    assert core.counters["rejected_stale"] == 0


def _feed(core, robot, seqs, err, t0=0.0, t_of=lambda s: s * 1.0):
    """One record per seq, its sim time ``t_of(seq)`` (one chart sample per sim second)."""
    return [
        core.ingest(replace(rec(robot, s, err), sim_time_s=t_of(s)), t0 + s * 0.01) for s in seqs
    ]


def test_future_sim_time_is_refused_and_cannot_silence_the_charts(tmp_path):
    core = _core(tmp_path, triggers={"baseline_n": 10, "use_ewma": False})
    _feed(core, "r1", range(20), 1e-4)  # baseline learnt at 1 sample per sim second
    assert not core.ingest(replace(rec("r1", 20, 1e-4), sim_time_s=1e10), 0.3)
    assert core.counters["rejected_sim_time_jump"] == 1
    hits = _feed(core, "r1", range(21, 60), 3e-4)  # a drift the CUSUM must catch
    assert any(hits) and core.triggers["cusum"] == 1


def test_sim_clock_restart_keeps_detection(tmp_path):
    core = _core(tmp_path, triggers={"baseline_n": 10, "use_ewma": False})
    _feed(core, "r1", range(1, 40), 1e-4, t_of=lambda s: 1000.0 + s)
    # the same session, but its sim clock starts again near 0 (a reset simulation)
    hits = _feed(core, "r1", range(40, 90), 3e-4, t0=1.0, t_of=lambda s: s - 40.0)
    assert any(hits) and core.triggers["cusum"] == 1


def test_restore_applies_the_current_declaration(tmp_path):
    db = str(tmp_path / "j.db")
    old = CoordinatorConfig(db=db, fleet={"c1": ["r1", "r2"], "c2": ["r3"]})
    core = FleetCore(old, Journal(db))
    for r, cell in (("r1", "c1"), ("r2", "c1"), ("r3", "c2")):
        core.ingest(rec(r, 0, 1e-4, cell=cell), 0.0)
    core.ingest(rec("r2", 1, 0.9e-3), 0.1)  # r2 waits for a slot
    core.ingest(rec("r1", 1, 0.9e-3), 0.1)
    core.tick(0.2)  # r1 calibrating, r2 pending
    core.journal.close()

    new = CoordinatorConfig(db=db, fleet={"c1": ["r1"], "c3": ["r3"]})  # r2 gone, r3 moved
    core2 = FleetCore(new, Journal(db))
    core2.restore(1.0)
    assert set(core2.views) == {"r1"}
    assert core2.counters["robots_undeclared"] == 2  # r2 removed, r3 moved
    assert "r2" not in core2.scheduler.requests
    core2.ingest(rec("r2", 2, 1e-4), 1.1)
    assert core2.counters["rejected_admission_unknown"] == 1
    core2.ingest(rec("r3", 1, 1e-4, cell="c2"), 1.2)  # its old cell: refused
    core2.ingest(rec("r3", 2, 1e-4, cell="c3"), 1.3)  # its declared cell: admitted
    core2.flush()
    assert core2.views["r3"].cell == "c3" and core2.scheduler.robots["r3"].cell == "c3"
    assert core2.counters["rejected_identity"] == 1
    core2.journal.close()
    core3 = FleetCore(new, Journal(db))  # and the same after one more restart
    core3.restore(2.0)
    assert set(core3.views) == {"r1", "r3"} and core3.views["r3"].cell == "c3"


def test_offline_robot_requeues_its_recalibration_and_audits_the_command(tmp_path):
    core = _core(tmp_path, stale_after_s=1.0)
    core.ingest(rec("r1", 0, 0.9e-3), 0.0)
    (cmd,) = core.tick(0.0)
    assert core.watchdog(2.0) == ["r1"]
    assert core.scheduler.requests["r1"].reason == "limit"  # still wanted
    assert [(r["cmd_id"], r["status"]) for r in core.journal.commands()] == [
        (cmd.cmd_id, "offline")
    ]
    assert core.tick(2.1) == []  # not sent to nobody
    core.ingest(rec("r1", 1, 0.9e-3), 3.0)
    (again,) = core.tick(3.0)
    assert (again.robot_id, again.action) == ("r1", "recalibrate") and again.cmd_id != cmd.cmd_id


def _calibrating_then_offline(core: FleetCore) -> str:
    """r1 over the limit, its recalibration accepted, then a liveliness blip: the command is
    dropped and the request waits again. Returns the dropped command's id."""
    core.ingest(rec("r1", 0, 0.9e-3), 0.0)
    (cmd,) = core.tick(0.0)
    core.on_ack(Ack(cmd.cmd_id, "r1", "accepted"), 0.1)
    core.on_liveliness("r1", False, 0.2, cell="c1")
    core.flush()
    assert "r1" in core.scheduler.requests
    return cmd.cmd_id


def _done_record(seq: int, cmd_id: str, status: str = "done") -> Telemetry:
    return replace(rec("r1", seq, 1e-4), last_cmd_id=cmd_id, last_cmd_status=status)


def _audit(core: FleetCore) -> list[tuple[str, str, str]]:
    return [(r["cmd_id"], r["action"], r["status"]) for r in core.journal.commands()]


def test_a_robot_that_finished_while_offline_is_not_recalibrated_again(tmp_path):
    core = _core(tmp_path)
    cid = _calibrating_then_offline(core)
    core.ingest(_done_record(1, cid), 1.0)  # back: its telemetry says it finished
    assert core.tick(1.0) == []
    assert core.scheduler.robots["r1"].calibrations == 1 and not core.scheduler.requests
    assert core.counters["acks_from_telemetry"] == 1
    core.ingest(_done_record(2, cid), 1.1)  # every later record repeats it: nothing more
    assert core.counters["acks_from_telemetry"] == 1 and core.counters["acks_ignored"] == 0
    assert core.scheduler.robots["r1"].calibrations == 1
    assert _audit(core) == [(cid, "recalibrate", "done")]


def test_a_done_ack_for_the_dropped_command_counts_and_a_rejected_one_keeps_the_request(tmp_path):
    core = _core(tmp_path)
    cid = _calibrating_then_offline(core)
    core.on_ack(Ack(cid, "r1", "done"), 0.5, cell="c2")  # the wrong cell: refused
    assert core.counters["rejected_ack_identity"] == 1 and "r1" in core.scheduler.requests
    core.on_ack(Ack(cid, "r1", "done"), 0.6, cell="c1")  # still offline: counted all the same
    assert core.scheduler.robots["r1"].calibrations == 1 and not core.scheduler.requests
    core.ingest(rec("r1", 1, 1e-4), 1.0)
    assert core.tick(1.0) == []

    other = _core(tmp_path / "other")
    cid = _calibrating_then_offline(other)
    other.ingest(_done_record(1, cid, "rejected"), 1.0)
    assert other.scheduler.robots["r1"].calibrations == 0
    (again,) = other.tick(1.0)  # refused: still needed
    assert (again.action, again.cmd_id) == ("recalibrate", "r1-2")


def test_the_dropped_command_survives_a_restart(tmp_path):
    core = _core(tmp_path)
    cid = _calibrating_then_offline(core)
    core.compact()  # in the snapshot ...
    core.journal.close()
    again = _core(tmp_path)
    again.restore(5.0)
    assert again.scheduler.dropped == {"r1": cid}
    again.ingest(_done_record(1, cid), 5.1)
    assert again.tick(5.1) == [] and again.scheduler.robots["r1"].calibrations == 1
    again.journal.close()
    third = _core(tmp_path)  # ... and replayed from the journal after it
    third.restore(6.0)
    assert third.scheduler.robots["r1"].calibrations == 1 and not third.scheduler.requests


def test_an_old_journal_replays_without_requeueing(tmp_path):
    """A journal written before offline robots' recalibrations were queued again: its offline
    event has no requeue flag, and the robot was not recalibrated again in that run."""
    core = _core(tmp_path)
    cid = _calibrating_then_offline(core)
    core.ingest(rec("r1", 1, 1e-4), 1.0)
    core.flush()
    core.journal.close()
    db = sqlite3.connect(str(tmp_path / "j.db"))
    rows = db.execute("SELECT seq, body FROM journal").fetchall()
    for seq, body in rows:
        ev = json.loads(body)
        if ev.get("kind") == "offline":
            del ev["requeue"]
            db.execute("UPDATE journal SET body=? WHERE seq=?", (json.dumps(ev), seq))
    db.commit()
    db.close()
    again = _core(tmp_path)
    again.restore(2.0)
    again.ingest(rec("r1", 2, 1e-4), 2.1)
    assert again.tick(2.1) == [] and not again.scheduler.requests
    again.ingest(_done_record(3, cid), 2.2)  # its done still counts the calibration
    assert again.scheduler.robots["r1"].calibrations == 1


def test_an_abort_held_for_an_offline_robot_is_not_undone(tmp_path):
    core = _core(tmp_path)
    _calibrating_then_offline(core)
    core.order("r1", "abort", 0.5)
    assert core.tick(0.6) == [] and not core.scheduler.requests
    core.ingest(rec("r1", 1, 1e-4), 1.0)
    (abort,) = core.tick(1.0)
    assert abort.action == "abort"
    core.on_ack(Ack(abort.cmd_id, "r1", "done"), 1.1, cell="c1")
    assert core.tick(1.2) == [] and core.tick(60.0) == []  # no recalibrate after it
    assert not core.scheduler.requests and not core.scheduler.inflight


def test_retired_robots_take_no_orders(tmp_path):
    core = _core(tmp_path, fleet={"c1": ["r1"]})
    _calibrating_then_offline(core)  # r1 keeps its counters: retired, not forgotten
    core.journal.close()
    again = _core(tmp_path, fleet={"c1": ["r2"]})
    again.restore(1.0)
    assert again.scheduler.robots["r1"].retired
    again.order("r1", "abort", 1.1)
    assert again.scheduler.orders == {} and again.tick(1.2) == []


def test_a_robot_still_calibrating_when_back_holds_its_slot_and_is_not_sent_a_second(tmp_path):
    core = _core(tmp_path)
    cid = _calibrating_then_offline(core)
    core.ingest(_done_record(1, cid, "accepted"), 1.0)  # back, still on the dropped command
    assert core.tick(1.0) == []  # no second recalibration
    assert cid in core.scheduler.inflight and core.scheduler.calibrating() == {"r1": "c1"}
    assert not core.scheduler.requests and not core.scheduler.dropped
    core.ingest(_done_record(2, cid, "accepted"), 1.1)  # repeated: nothing more
    assert core.counters["acks_from_telemetry"] == 1
    core.ingest(_done_record(3, cid), 1.2)
    assert core.scheduler.robots["r1"].calibrations == 1 and not core.scheduler.inflight
    assert core.tick(1.3) == []
    assert _audit(core) == [(cid, "recalibrate", "done")]
    core.journal.close()
    again = _core(tmp_path)  # the journal replays to the same state
    again.restore(5.0)
    assert again.scheduler.robots["r1"].calibrations == 1 and not again.scheduler.requests
