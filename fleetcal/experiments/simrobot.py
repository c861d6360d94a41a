"""A scripted robot fleet for tests and benchmarks: real agents, synthetic error signals.

Not a calibration simulation (that is the cell runner's job): each robot's error follows a
baseline plus noise, optional linear drift and an optional step at a set time, so tests and the
benchmark know exactly when a limit is crossed. Robots obey commands the way the agent contract
says: recalibrate -> ack accepted, state calibrating for ``calib_s``, error back to baseline,
ack done; abort -> stop calibrating at once; resume -> back to producing.

Run as a process: ``python -m fleetcal.experiments.simrobot SPEC.json`` writes a JSON result file.
"""

from __future__ import annotations

import os

# Small linear solves only: a BLAS thread pool just fights the zenoh threads on few cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fleetcal.fleet.agent import CoordinatorPresence, RobotTelemetryAgent, agent_config
from fleetcal.fleet.codec import Command, Telemetry
from fleetcal.fleet.keys import shard_prefix
from fleetcal.fleet.transport import Transport


@dataclass
class SimRobot:
    robot_id: str
    cell: str
    base_m: float
    drift_m_per_s: float = 0.0
    step_at_s: float | None = None
    step_m: float = 0.0
    state: str = "producing"
    cal_started: float = 0.0
    last_cal: float = 0.0
    calibrations: int = 0
    step_done: bool = False
    cmd: Command | None = None
    crossed_at: float | None = None  # wall clock of the first published record over the limit

    def error(self, t: float, rng: np.random.Generator, noise_m: float) -> float:
        e = self.base_m + self.drift_m_per_s * (t - self.last_cal)
        if self.step_at_s is not None and t >= self.step_at_s and not self.step_done:
            e += self.step_m
        return max(0.0, e + noise_m * float(rng.standard_normal()))


@dataclass
class SimResult:
    published: int = 0
    commands: list[dict] = field(default_factory=list)
    latencies_s: list[float] = field(default_factory=list)
    duplicates: int = 0
    calibrations: dict[str, int] = field(default_factory=dict)
    max_concurrent: dict[str, int] = field(default_factory=dict)
    overlap_violations: int = 0
    ticks_late: int = 0
    executed: list[str] = field(default_factory=list)  # recalibrations carried out, by cmd id
    #: records published while the shard's coordinator token was absent (kept producing)
    published_coordinator_down: int = 0
    coordinator_outages: int = 0
    #: robot -> [cmd_id, status] its telemetry reported last (its last calibration)
    last_reported: dict[str, list[str]] = field(default_factory=dict)


def run(spec: dict) -> SimResult:
    """Run the fleet described by ``spec`` (see tests/fleet/conftest.py for the fields)."""
    rng = np.random.default_rng(spec.get("seed", 0))
    rate = float(spec.get("rate_hz", 10.0))
    duration = float(spec.get("duration_s", 5.0))
    limit = float(spec.get("limit_m", 0.5e-3))
    noise = float(spec.get("noise_m", 2e-6))
    calib_s = float(spec.get("calib_s", 0.5))
    freeze_at = spec.get("freeze_at_s")
    no_ack = set(spec.get("no_ack", []))
    overlaps = {frozenset(p) for p in spec.get("overlaps", [])}
    tr = Transport(
        agent_config(
            [spec["endpoint"]],
            spec.get("mode", "peer"),
            spec.get("user"),
            spec.get("password"),
            overrides=spec.get("zenoh"),
        )
    )
    robots: dict[str, SimRobot] = {}
    agents: list[RobotTelemetryAgent] = []
    prefix = shard_prefix(spec["site"], spec.get("group"))
    presence = CoordinatorPresence(tr, prefix)
    for cell, ids in spec["cells"].items():
        agents.append(
            RobotTelemetryAgent(
                spec["endpoint"],
                spec["site"],
                cell,
                ids,
                batch=spec.get("batch", True),
                transport=tr,
                group=spec.get("group"),
                presence=presence,
            )
        )
        for r in ids:
            p = spec.get("robots", {}).get(r, {})
            robots[r] = SimRobot(
                r,
                cell,
                base_m=p.get("base_m", spec.get("base_m", 1e-4)),
                drift_m_per_s=p.get("drift_m_per_s", 0.0),
                step_at_s=p.get("step_at_s"),
                step_m=p.get("step_m", 0.0),
            )
    res = SimResult()
    # until_calibrated: stop early once every stepped robot has been calibrated (tests)
    until = bool(spec.get("until_calibrated", False))
    stepped = [r for r, rb in robots.items() if rb.step_at_s is not None]
    time.sleep(float(spec.get("warmup_s", 0.5)))
    # wait_coordinator_s: start once the coordinator's token is seen (its subscriptions were
    # declared before it), so a benchmark does not count records sent before any route existed
    deadline = time.monotonic() + float(spec.get("wait_coordinator_s", 0.0))
    while not presence.online and time.monotonic() < deadline:
        time.sleep(0.02)
    t0 = time.monotonic()
    next_tick = t0
    i = 0
    while True:
        now = time.monotonic()
        t = now - t0
        if t >= duration or (
            until
            and all(robots[r].calibrations for r in stepped)
            and all(rb.state == "producing" for rb in robots.values())
        ):
            break
        wall = time.time()
        frozen = freeze_at is not None and t >= freeze_at
        for ag in agents:
            for cmd in ag.poll_commands():
                _obey(ag, robots[cmd.robot_id], cmd, t, wall, res, no_ack, limit)
        for rb in robots.values():
            if rb.state == "calibrating" and t - rb.cal_started >= calib_s:
                rb.state, rb.last_cal, rb.step_done = "producing", t, True
                rb.calibrations += 1
                if rb.cmd is not None:
                    res.executed.append(rb.cmd.cmd_id)
                if rb.cmd is not None and rb.robot_id not in no_ack:
                    _agent_of(agents, rb.cell).ack(rb.cmd, "done")
                rb.cmd = None
        _check(robots, overlaps, res)
        if not frozen:
            for ag in agents:
                recs = []
                for r in ag.robot_ids:
                    rb = robots[r]
                    err = rb.error(t, rng, noise) if rb.state != "calibrating" else rb.base_m
                    if err > limit and rb.crossed_at is None and rb.state == "producing":
                        rb.crossed_at = wall
                    recs.append(
                        Telemetry(
                            robot_id=r,
                            sim_time_s=t,
                            seq=i,
                            error_ewma_m=min(err, 1.0),
                            residual_rms_m=min(err, 1.0),
                            temperature_k=295.0,
                            payload_kg=0.0,
                            state=rb.state,
                            time_since_calibration_s=t - rb.last_cal,
                            cell=rb.cell,
                            sent_at=wall,
                        )
                    )
                sent = ag.publish(recs)
                res.published += sent
                if not presence.online:
                    res.published_coordinator_down += sent
        i += 1
        next_tick += 1.0 / rate
        delay = next_tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            res.ticks_late += 1
    # keep answering commands a little longer so in-flight work can finish
    end = time.monotonic() + float(spec.get("linger_s", 0.0))
    while time.monotonic() < end:
        for ag in agents:
            for cmd in ag.poll_commands():
                _obey(ag, robots[cmd.robot_id], cmd, duration, time.time(), res, no_ack, limit)
        time.sleep(0.01)
    res.duplicates = sum(a.counters["duplicates"] for a in agents)
    res.calibrations = {r: rb.calibrations for r, rb in robots.items() if rb.calibrations}
    res.coordinator_outages = presence.outages
    res.last_reported = {
        r: list(ag.last_command(r)) for ag in agents for r in ag.robot_ids if ag.last_command(r)[0]
    }
    for ag in agents:
        ag.close()
    tr.close()
    return res


def _agent_of(agents: list[RobotTelemetryAgent], cell: str) -> RobotTelemetryAgent:
    return next(a for a in agents if a.cell == cell)


def _obey(
    ag,
    rb: SimRobot,
    cmd: Command,
    t: float,
    wall: float,
    res: SimResult,
    no_ack: set[str],
    limit: float,
) -> None:
    res.commands.append(
        {
            "cmd_id": cmd.cmd_id,
            "robot": cmd.robot_id,
            "action": cmd.action,
            "reason": cmd.reason,
            "attempt": cmd.attempt,
            "t_recv": wall,
        }
    )
    if cmd.action == "recalibrate" and rb.crossed_at is not None:
        res.latencies_s.append(ag.received_at.get(cmd.cmd_id, wall) - rb.crossed_at)
        rb.crossed_at = None
    if rb.robot_id in no_ack:
        return
    if cmd.action == "recalibrate":
        if rb.state == "calibrating":
            ag.ack(cmd, "rejected")
            return
        rb.state, rb.cal_started, rb.cmd = "calibrating", t, cmd
        ag.ack(cmd, "accepted")
    elif cmd.action == "abort":
        rb.state, rb.cmd = "producing", None
        ag.ack(cmd, "done")
    else:  # resume
        rb.state = "producing"
        ag.ack(cmd, "done")


def _check(robots: dict[str, SimRobot], overlaps: set[frozenset[str]], res: SimResult) -> None:
    by_cell: dict[str, set[str]] = {}
    for r, rb in robots.items():
        if rb.state == "calibrating":
            by_cell.setdefault(rb.cell, set()).add(r)
    for cell, rs in by_cell.items():
        res.max_concurrent[cell] = max(res.max_concurrent.get(cell, 0), len(rs))
        res.overlap_violations += sum(1 for p in overlaps if p <= rs)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    spec = json.loads(Path(argv[0]).read_text())
    res = run(spec)
    with open(spec["out"], "w") as f:
        json.dump(res.__dict__, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
