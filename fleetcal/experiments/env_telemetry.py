"""Telemetry from the PettingZoo env: a wrapper that publishes a ``work_cell_v0`` parallel env's
robots to the fleet coordinator after every step and obeys its commands.

The env's infos carry the true error (privileged); the telemetry carries only what a robot
knows: the residual RMS of this iteration's tracker points against its estimate and its EWMA
(both from the wrapped CalibrationCell), the cell's temperature and payload. Commands, as in
``fleetcal run --telemetry``: ``abort`` holds an agent (its actions are zeroed, so its estimate
freezes while production goes on), ``resume`` and ``recalibrate`` release it; every command is
acked ``done``. The wrapper is in fleet/ because cells/ never imports the fleet.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fleetcal.fleet import keys
from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.codec import Telemetry
from fleetcal.fleet.config import CoordinatorConfig

AMBIENT_K = 293.15
DEFAULT_SITE: str = CoordinatorConfig.model_fields["site"].default  # the coordinator's default


class TelemetryParallelEnv:
    """Wraps a ``fleetcal.cells.work_cell_v0`` parallel env (anything with ``.cell``, a
    CalibrationCell); every other attribute is the wrapped env's."""

    def __init__(
        self,
        env: Any,
        endpoint: str | None = None,
        *,
        site: str = DEFAULT_SITE,
        cell: str | None = None,
        agent: RobotTelemetryAgent | None = None,
        batch: bool = True,
    ) -> None:
        self.env = env
        self.cell_name = cell or env.cell.loaded.scenario.name.replace("_", "-")
        # telemetry speaks robot ids (the scenario's), the env's agents are arm_<i>
        self.robot_of = dict(getattr(env, "robot_ids", {a: a for a in env.possible_agents}))
        ids = [self.robot_of[a] for a in env.possible_agents]
        if agent is None:
            if endpoint is None:
                raise ValueError("give an endpoint or an agent")
            name, group = keys.split_prefix(site)  # site, or site/group for a shard
            agent = RobotTelemetryAgent(
                endpoint, name, self.cell_name, ids, batch=batch, group=group
            )
        self.agent = agent
        self.held = dict.fromkeys(ids, False)
        self.calibrations = dict.fromkeys(ids, 0)
        self.published = 0
        self._last_cal_s = dict.fromkeys(ids, 0.0)
        self._seq = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, seed: int | None = None, options: dict | None = None):
        out = self.env.reset(seed=seed, options=options)
        self._last_cal_s = dict.fromkeys(self._last_cal_s, 0.0)
        return out

    def step(self, actions: dict[str, np.ndarray]):
        acts = {
            a: (np.zeros_like(np.asarray(v, float)) if self.held.get(self.robot_of[a]) else v)
            for a, v in actions.items()
        }
        out = self.env.step(acts)
        self._publish()
        self.obey()
        return out

    def _publish(self) -> None:
        cell = self.env.cell
        now_s = cell.iteration * cell.loaded.scenario.iteration_period_s
        outcome = cell.outcome
        records = []
        for i, agent in enumerate(self.env.possible_agents):
            a = self.robot_of[agent]
            ewma = float(cell.ewma_mm[i]) if np.isfinite(cell.ewma_mm[i]) else 0.0
            resid = float(cell.residual_mm[i]) if np.isfinite(cell.residual_mm[i]) else ewma
            records.append(
                Telemetry(
                    robot_id=a,
                    cell=self.cell_name,
                    sim_time_s=now_s,
                    seq=self._seq,
                    error_ewma_m=min(ewma * 1e-3, 1.0),
                    residual_rms_m=min(resid * 1e-3, 1.0),
                    temperature_k=AMBIENT_K + float(outcome.temperature_reading_K[i]),
                    payload_kg=float(outcome.payload_declared_kg[i]),
                    state="fault" if self.held[a] else "producing",
                    time_since_calibration_s=now_s - self._last_cal_s[a],
                )
            )
        self._seq += 1
        self.published += self.agent.publish(records)

    def obey(self) -> None:
        """Act on (and ack) the commands received so far; step() calls it after publishing."""
        cell = self.env.cell
        now_s = cell.iteration * cell.loaded.scenario.iteration_period_s
        for cmd in self.agent.poll_commands():
            if cmd.robot_id not in self.held:
                continue
            self.held[cmd.robot_id] = cmd.action == "abort"
            if cmd.action == "recalibrate":
                self.calibrations[cmd.robot_id] += 1
                self._last_cal_s[cmd.robot_id] = now_s
            self.agent.ack(cmd, "done")

    def close(self) -> None:
        self.agent.close()
        self.env.close()
