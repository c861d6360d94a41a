"""Publishes a running scenario's robots to the fleet coordinator and obeys its commands.

Each episode is its own cell (`<scenario>-<calibrator>-ep<N>`) on site `sim`, so concurrent
or successive episodes never share robot identities. Commands: `abort` holds the robot's
calibrator (its estimate freezes while production goes on), `resume` releases it,
`recalibrate` releases it and counts a calibration; every command is acked.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.codec import Telemetry


class TelemetryObserver:
    def __init__(
        self,
        endpoint: str,
        scenario: str,
        calibrator: str,
        episode: int,
        robot_ids: list[str],
        period_s: float,
    ) -> None:
        self.cell = f"{scenario}-{calibrator}-ep{episode}".replace("_", "-")
        self.robot_ids = robot_ids
        self.period_s = period_s
        self.agent = RobotTelemetryAgent(endpoint, "sim", self.cell, robot_ids)
        self.held = np.zeros(len(robot_ids), dtype=bool)
        self.ewma = np.full(len(robot_ids), np.nan)
        self.last_cal_s = np.zeros(len(robot_ids))
        self.calibrations = np.zeros(len(robot_ids), dtype=int)

    def update_allowed(self, arm: int) -> bool:
        return not self.held[arm]

    def _obey(self, now_s: float) -> None:
        for cmd in self.agent.poll_commands():
            if cmd.robot_id not in self.robot_ids:
                continue
            a = self.robot_ids.index(cmd.robot_id)
            if cmd.action == "abort":
                self.held[a] = True
            elif cmd.action in ("resume", "recalibrate"):
                self.held[a] = False
                if cmd.action == "recalibrate":
                    self.calibrations[a] += 1
                    self.last_cal_s[a] = now_s
            self.agent.ack(cmd, "done")

    def after_iteration(
        self,
        k: int,
        sim: CellSimulation,
        out: IterationOutcome,
        residual_mm: np.ndarray,
        error_mm: np.ndarray,
    ) -> None:
        now_s = (k + 1) * self.period_s
        records = []
        for a, rid in enumerate(self.robot_ids):
            r = residual_mm[a]
            if np.isfinite(r):
                self.ewma[a] = r if np.isnan(self.ewma[a]) else 0.2 * r + 0.8 * self.ewma[a]
            est = float(self.ewma[a]) if np.isfinite(self.ewma[a]) else 0.0
            records.append(
                Telemetry(
                    robot_id=rid,
                    sim_time_s=now_s,
                    seq=k,
                    error_ewma_m=est * 1e-3,
                    residual_rms_m=(float(r) if np.isfinite(r) else est) * 1e-3,
                    temperature_k=293.15 + float(out.temperature_K[a]),
                    payload_kg=float(out.conditions.payload_kg[a]),
                    state="producing" if not self.held[a] else "fault",
                    time_since_calibration_s=now_s - self.last_cal_s[a],
                    cell=self.cell,
                )
            )
        self.agent.publish(records)
        self._obey(now_s)

    def close(self) -> None:
        self.agent.close()
