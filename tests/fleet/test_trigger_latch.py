"""A trigger stays latched until its calibration is done: a record the robot sent before its
``done`` ack, but that the coordinator takes after it (acks have their own FIFO and a higher
priority, so they overtake telemetry), must not order a second recalibration."""

from __future__ import annotations

import time

from fleet_procs import wait_for

from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.codec import Ack, Telemetry
from fleetcal.fleet.config import CoordinatorConfig
from fleetcal.fleet.core import FENCE_RECORDS, FleetCore
from fleetcal.fleet.store import Journal


def _rec(seq: int, err: float, last: tuple[str, str] = ("", "")) -> Telemetry:
    """A record as the agent sends it: ``last`` is the (command, status) it last acked."""
    return Telemetry(
        robot_id="r1",
        sim_time_s=float(seq),
        seq=seq,
        error_ewma_m=err,
        residual_rms_m=err,
        temperature_k=296.0,
        payload_kg=2.0,
        state="producing",
        time_since_calibration_s=float(seq),
        cell="c1",
        sent_at=100.0 + seq,
        last_cmd_id=last[0],
        last_cmd_status=last[1],
    )


def _core(tmp_path) -> FleetCore:
    cfg = CoordinatorConfig(db=str(tmp_path / "j.db"))
    return FleetCore(cfg, Journal(cfg.db))


def test_a_record_sent_before_done_does_not_rearm_the_trigger(tmp_path):
    core = _core(tmp_path)
    assert core.ingest(_rec(0, 0.8e-3), 0.0)
    (cmd,) = core.tick(0.0)
    core.on_ack(Ack(cmd.cmd_id, "r1", "accepted", 100.2), 0.3)
    core.on_ack(Ack(cmd.cmd_id, "r1", "done", 100.3), 0.3)
    assert not core.ingest(_rec(1, 0.8e-3), 0.3)  # sent before the acks, taken after
    assert core.tick(0.3) == [] and core.counters["records_before_done"] == 1
    assert core.views["r1"].seq == 1  # still applied to the robot's state
    done = (cmd.cmd_id, "done")
    assert not core.ingest(_rec(2, 0.1e-3, done), 0.4)  # reports the done: the fence is gone
    assert core.ingest(_rec(3, 0.8e-3, done), 0.5)  # over the limit again, after: re-armed
    assert [c.cmd_id for c in core.tick(0.5)] == ["r1-2"]
    assert core.counters["records_before_done"] == 1


def test_no_clock_is_trusted_a_far_future_ack_mutes_nothing(tmp_path):
    core = _core(tmp_path)
    core.ingest(_rec(0, 0.8e-3), 0.0)
    (cmd,) = core.tick(0.0)
    core.on_ack(Ack(cmd.cmd_id, "r1", "done", 1e300), 0.3)
    assert core.ingest(_rec(1, 0.8e-3, (cmd.cmd_id, "done")), 0.3)


def test_a_publisher_that_never_reports_commands_is_fenced_a_few_records_only(tmp_path):
    core = _core(tmp_path)
    core.ingest(_rec(0, 0.8e-3), 0.0)
    (cmd,) = core.tick(0.0)
    core.on_ack(Ack(cmd.cmd_id, "r1", "done", 0.0), 0.3)
    kept = [core.ingest(_rec(k, 0.8e-3), 0.3 + k) for k in range(1, FENCE_RECORDS + 2)]
    assert kept == [False] * FENCE_RECORDS + [True]


def test_no_second_recalibration_after_done_over_zenoh(coordinator):
    """The reported sequence, three times: within one robot tick a record over the limit, then
    accepted and done for the command; then records well under the limit. Exactly one command
    per round, and the next round's excursion is still caught."""
    c = coordinator({"site": "latch"})
    agent = RobotTelemetryAgent(c.endpoint, site="latch", cell="c1", robot_ids=["r1"])
    seq = iter(range(10_000))

    def pub(err: float) -> None:
        agent.publish([_rec(next(seq), err)])  # the agent fills in its last command

    try:
        wait_for(lambda: agent.coordinator_online, 20.0, what="the coordinator's token")
        for _ in range(3):
            pub(1e-4)
        issued = []
        for _round in range(3):
            pub(0.8e-3)
            cmds = wait_for(agent.poll_commands, 10.0, what="a recalibration command")
            issued += [x.cmd_id for x in cmds]
            pub(0.8e-3)  # this tick's record, still over the limit
            agent.ack(cmds[0], "accepted")
            agent.ack(cmds[0], "done")
            for _ in range(3):
                time.sleep(0.1)
                pub(1e-4)
            time.sleep(0.6)  # a spurious command comes ~50 ms after the done
            issued += [x.cmd_id for x in agent.poll_commands()]
        assert issued == ["r1-1", "r1-2", "r1-3"]
    finally:
        agent.close()
    assert c.stop() == 0
    stopped = next(e for e in c.logs() if e.get("msg") == "coordinator stopped")
    assert stopped["counters"]["decisions_issue"] == 3
