"""The robot side of the fleet_factory comparison: cells of arms that produce, spot-check,
publish telemetry and obey the coordinator's recalibration commands.

Each arm PRODUCES with a frozen parameter estimate. Every iteration the tracker points the cell
simulation delivers are a cheap spot check: their residual RMS against the estimate in use,
smoothed by an EWMA (paper Eq. 9), is the error signal the robot reports. On ``recalibrate`` the
robot acks ``accepted``, stops producing for ``calibration_iterations`` iterations while a fresh
calibrator (warm-started at the old estimate) consumes that window's measurements, then adopts
the new estimate and acks ``done``. The TRUE error of the estimate in use (E_rms on the
validation poses, as the episode runner computes it) is recorded every iteration for scoring;
the robot never sees it.

Sim time and wall time are decoupled: an iteration takes as long as its computation plus a
short wait (``command_wait_s``) for the coordinator's answer to this iteration's telemetry, so a
command triggered by iteration k's record starts the calibration at iteration k + 1 unless the
network is slower than that wait.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.metrics import e_rms_mm
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario, with_overrides
from fleetcal.experiments.factory_settings import CellSpec, FactorySettings
from fleetcal.fleet import keys
from fleetcal.fleet.agent import RobotTelemetryAgent, agent_config
from fleetcal.fleet.codec import Command, Telemetry
from fleetcal.fleet.transport import Transport
from fleetcal.policies.base import Calibrator
from fleetcal.policies.problem import problem_for
from fleetcal.policies.registry import make_calibrator

PRODUCING, CALIBRATING = 0, 1
AMBIENT_K = 293.15


def shifted(loaded: LoadedScenario, shift: int, total: int) -> LoadedScenario:
    """The scenario with every disturbance start moved by ``shift`` iterations (wrapping
    around the ``total`` simulated iterations), so cells built from one template differ."""
    if not shift:
        return loaded
    ds = [
        d.model_copy(update={"start": (d.start + shift) % total})
        for d in loaded.scenario.disturbances
    ]
    return with_overrides(loaded, disturbances=ds)


@dataclass
class _Calibration:
    cmd: Command
    calibrator: Calibrator
    remaining: int


@dataclass
class CellLog:
    """What a cell's robots did and what their error truly was (arrays are (A, K))."""

    robot_ids: list[str]
    state: np.ndarray
    e_true_mm: np.ndarray
    residual_mm: np.ndarray
    ewma_mm: np.ndarray
    payload_kg: np.ndarray
    commands: list[dict] = field(default_factory=list)


class FactoryCell:
    def __init__(
        self, spec: CellSpec, loaded: LoadedScenario, settings: FactorySettings, iterations: int
    ) -> None:
        total = settings.commission_iterations + iterations
        self.spec, self.settings, self.iterations = spec, settings, iterations
        self.sim = CellSimulation(shifted(loaded, spec.disturbance_shift, total), spec.episode)
        self.dt = self.sim.dt
        self.local_ids = list(loaded.robot_ids)
        self.robot_ids = [f"{spec.name}-{r}" for r in self.local_ids]
        for r in self.robot_ids:
            keys.check_name(r, "robot")
        A = self.sim.n_arms
        self.problems = [problem_for(self.sim, a) for a in range(A)]
        self.models = [self._fresh(a) for a in range(A)]
        self.pending: list[Command | None] = [None] * A
        self.calib: list[_Calibration | None] = [None] * A
        self.ewma = np.full(A, np.nan)
        self.last_cal_s = np.zeros(A)
        self.seq = 0
        self.done_acks: list[Command] = []
        shape = (A, iterations)
        self.log = CellLog(
            self.robot_ids,
            np.zeros(shape, dtype=np.int8),
            np.zeros(shape),
            np.full(shape, np.nan),
            np.full(shape, np.nan),
            np.zeros(shape),
        )

    def _fresh(self, a: int, start: np.ndarray | None = None) -> Calibrator:
        s = self.settings
        cal = make_calibrator(s.calibrator, dict(s.calibrator_options))
        cal.reset(self.problems[a])
        if start is not None:
            cal.x = start.copy()
        return cal

    def commission(self) -> None:
        """Initial calibration of every arm before the first shift (not scored, no telemetry)."""
        for _ in range(self.settings.commission_iterations):
            out = self.sim.step()
            ctxs = contexts_for(self.sim, out)
            for a, cal in enumerate(self.models):
                cal.update(out.batches[a], ctxs[a])
        self.last_cal_s[:] = self.sim.iteration * self.dt

    def step(self, k: int) -> list[Telemetry]:
        """Scored iteration k: simulate, calibrate or spot-check, return the telemetry."""
        out = self.sim.step()
        ctxs = contexts_for(self.sim, out)
        now_s = self.sim.iteration * self.dt
        lam = self.settings.telemetry_ewma_lambda
        records = []
        for a in range(self.sim.n_arms):
            payload = float(out.conditions.payload_kg[a])
            if self.pending[a] is not None and self.calib[a] is None:
                cal = self._fresh(a, self.models[a].x)
                self.calib[a] = _Calibration(
                    self.pending[a], cal, self.settings.calibration_iterations
                )
                self.pending[a] = None
            model = self.models[a]
            self.log.e_true_mm[a, k] = e_rms_mm(
                out.validation_truth[a], model.predict(self.sim.validation_q[a], payload)
            )
            bs = out.batches[a]
            resid = np.nan
            if sum(len(b) for b in bs):
                qs = np.concatenate([b.q for b in bs])
                resid = e_rms_mm(np.concatenate([b.points for b in bs]), model.predict(qs, payload))
            c = self.calib[a]
            state = CALIBRATING if c is not None else PRODUCING
            if c is not None:
                c.calibrator.update(bs, ctxs[a])
                c.remaining -= 1
                if c.remaining == 0:  # adopt the new estimate from the next iteration on
                    self.models[a] = c.calibrator
                    self.calib[a] = None
                    self.last_cal_s[a] = now_s
                    self.ewma[a] = np.nan  # a new model: its error signal starts afresh
                    self.done_acks.append(c.cmd)
            elif np.isfinite(resid):
                e = self.ewma[a]
                self.ewma[a] = resid if np.isnan(e) else lam * resid + (1 - lam) * e
            self.log.state[a, k] = state
            self.log.residual_mm[a, k] = resid
            self.log.ewma_mm[a, k] = self.ewma[a]
            self.log.payload_kg[a, k] = payload
            est = float(self.ewma[a]) if np.isfinite(self.ewma[a]) else 0.0
            records.append(
                Telemetry(
                    robot_id=self.robot_ids[a],
                    cell=self.spec.name,
                    sim_time_s=now_s,
                    seq=self.seq,
                    error_ewma_m=min(est * 1e-3, 1.0),
                    residual_rms_m=min((resid if np.isfinite(resid) else est) * 1e-3, 1.0),
                    temperature_k=AMBIENT_K + float(out.temperature_reading_K[a]),
                    payload_kg=payload,
                    state="calibrating" if state == CALIBRATING else "producing",
                    time_since_calibration_s=now_s - self.last_cal_s[a],
                )
            )
        self.seq += 1
        return records

    def obey(self, k: int, cmds: list[Command], agent: RobotTelemetryAgent) -> None:
        """Act on commands received after iteration k's telemetry (they start at k + 1)."""
        for cmd in cmds:
            a = self.robot_ids.index(cmd.robot_id)
            self.log.commands.append(
                {
                    "iteration": k,
                    "robot": cmd.robot_id,
                    "cmd_id": cmd.cmd_id,
                    "action": cmd.action,
                    "reason": cmd.reason,
                }
            )
            if cmd.action == "recalibrate":
                if self.calib[a] is not None or self.pending[a] is not None:
                    agent.ack(cmd, "rejected")  # already calibrating: one at a time
                    continue
                self.pending[a] = cmd
                agent.ack(cmd, "accepted")
            else:  # abort: drop the calibration in progress, keep the old estimate; resume
                if cmd.action == "abort":
                    self.pending[a] = None
                    self.calib[a] = None
                agent.ack(cmd, "done")

    def flush_done(self, agent: RobotTelemetryAgent) -> None:
        for cmd in self.done_acks:
            agent.ack(cmd, "done")
        self.done_acks.clear()


@dataclass
class FloorResult:
    cells: list[FactoryCell]
    status: dict
    wall_s: float
    late_commands: int


def fetch_status(transport: Transport, site: str, timeout_s: float = 10.0) -> dict:
    """The coordinator's status snapshot (queryable); {} if it never answers."""
    import json

    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        replies = transport.get(keys.status(site), timeout_s=1.0)
        if replies:
            return json.loads(replies[0])
        time.sleep(0.1)
    return {}


def run_floor(
    scenario: str | Path,
    settings: FactorySettings,
    endpoint: str,
    iterations: int,
    progress: Callable[[int, int], None] | None = None,
) -> FloorResult:
    """Run every cell for ``iterations`` scored iterations against the coordinator at
    ``endpoint`` (one zenoh session, one batching agent per cell)."""
    loaded = load_scenario(scenario)
    cells = [FactoryCell(spec, loaded, settings, iterations) for spec in settings.cells]
    for c in cells:
        c.commission()
    transport = Transport(agent_config([endpoint]))
    agents = [
        RobotTelemetryAgent(
            site=settings.site,
            cell=c.spec.name,
            robot_ids=c.robot_ids,
            batch=True,
            transport=transport,
        )
        for c in cells
    ]
    try:
        if not fetch_status(transport, settings.site):
            raise RuntimeError(f"no coordinator answers at {endpoint}")
        t0 = time.perf_counter()
        for k in range(iterations):
            for c, ag in zip(cells, agents, strict=True):
                ag.publish(c.step(k))
                c.flush_done(ag)
            time.sleep(settings.command_wait_s)
            for c, ag in zip(cells, agents, strict=True):
                c.obey(k, ag.poll_commands(), ag)
            if progress is not None:
                progress(k + 1, iterations)
        wall = time.perf_counter() - t0
        time.sleep(1.0)  # let the last acks land and the snapshot refresh (every 0.5 s)
        late = sum(len(ag.poll_commands()) for ag in agents)
        status = fetch_status(transport, settings.site)
    finally:
        for ag in agents:
            ag.close()
        transport.close()
    return FloorResult(cells, status, wall, late)
