"""Publishes a running scenario's robots to the fleet coordinator and obeys its commands.

Identity: one run is one cell, named after the scenario (``multi_robot_cell`` ->
``multi-robot-cell``), and its robots keep one id for the whole run, ``<cell>.<robot id>``
(``multi-robot-cell.ur5_a``). Every calibrator-episode is a successive session of those same
robots: the sim clock and the sequence numbers run on, the robot's error estimate restarts with
each session. That is what an operator expects on the status page: four arms of one cell, not
one cell per episode (and the coordinator binds a robot id to the first cell it sees it in, so
reusing ids across per-episode cells would be rejected). The cell prefix keeps the ``r0`` of
one scenario apart from the ``r0`` of another on the same site. A later run of the same scenario
continues the sequence numbers the coordinator last saw.

Commands: ``abort`` holds the robot's calibrator (its estimate freezes while production goes
on), ``resume`` releases it, ``recalibrate`` releases it and counts a calibration; every command
is acked.
"""

from __future__ import annotations

import json
import time

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.fleet import keys
from fleetcal.fleet.agent import RobotTelemetryAgent
from fleetcal.fleet.codec import Telemetry
from fleetcal.fleet.config import CoordinatorConfig

#: The site both `fleetcal run --telemetry` and `fleetcal coordinator` use unless told otherwise.
DEFAULT_SITE: str = CoordinatorConfig.model_fields["site"].default


def cell_name(scenario: str) -> str:
    return scenario.replace("_", "-")


def _prefix(status: dict) -> str:
    """The key prefix a coordinator's status names: its site, or site/group for a shard."""
    site, group = status.get("site", "?"), status.get("group")
    return str(status.get("prefix") or (f"{site}/{group}" if group else site))


class TelemetryObserver:
    """One agent for the whole run; call :meth:`start_session` before every episode."""

    def __init__(
        self,
        endpoint: str,
        scenario: str,
        robot_ids: list[str],
        period_s: float,
        site: str = DEFAULT_SITE,
    ) -> None:
        #: the shard prefix of every key: ``site``, or ``site/group`` for a sharded site
        self.site = site
        self.cell = cell_name(scenario)
        self.local_ids = list(robot_ids)
        self.robot_ids = [f"{self.cell}.{r}" for r in robot_ids]
        self.period_s = period_s
        name, group = keys.split_prefix(site)
        self.agent = RobotTelemetryAgent(endpoint, name, self.cell, self.robot_ids, group=group)
        n = len(robot_ids)
        self.held = np.zeros(n, dtype=bool)
        self.ewma = np.full(n, np.nan)
        self.last_cal_s = np.zeros(n)
        self.calibrations = np.zeros(n, dtype=int)
        self.commands = 0
        self.seq = 0
        self.clock_s = 0.0  # sim time at the start of the current session
        self.now_s = 0.0
        self.session = ""

    # ---------------------------------------------------------------- coordinator
    def check_coordinator(self, timeout_s: float = 3.0) -> str | None:
        """Wait up to ``timeout_s`` for the coordinator of this site to answer its status query.

        Returns None when it answered (and continues the sequence numbers it has for these
        robots), else a one-line warning that says what did answer, if anything."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            replies = self.agent.transport.get(keys.status(self.site), max(0.2, min(1.0, left)))
            if replies:
                self._continue_sequence(replies[0])
                return None
            if time.monotonic() >= deadline:
                break
            time.sleep(0.1)
        other = self.agent.transport.get(keys.ALL_STATUS, 0.5)
        sites = sorted({_prefix(json.loads(r)) for r in other})
        if sites:
            return (
                f"the coordinator answers for site {', '.join(map(repr, sites))}, not "
                f"{self.site!r}: its telemetry goes nowhere; pass --site {sites[0]}"
            )
        return (
            f"no coordinator answered within {timeout_s:.0f} s for site {self.site!r}; "
            "telemetry goes nowhere until one listens there (start `fleetcal coordinator`)"
        )

    def _continue_sequence(self, raw: bytes) -> None:
        robots = json.loads(raw).get("robots", {})
        # a robot a restarted coordinator has not heard from yet has no seq (null)
        last = [robots[r]["seq"] for r in self.robot_ids if r in robots]
        last = [v for v in last if isinstance(v, int) and not isinstance(v, bool)]
        if last:
            self.seq = max(last) + 1

    # ---------------------------------------------------------------- sessions
    def start_session(self, calibrator: str, episode: int) -> None:
        """A new calibrator-episode of the same robots: the clock runs on, estimates restart."""
        self.clock_s = self.now_s
        self.session = f"{calibrator}-ep{episode}"
        self.ewma[:] = np.nan
        self.last_cal_s[:] = self.clock_s

    def update_allowed(self, arm: int) -> bool:
        return not self.held[arm]

    def _obey(self, now_s: float) -> None:
        for cmd in self.agent.poll_commands():
            if cmd.robot_id not in self.robot_ids:
                continue
            a = self.robot_ids.index(cmd.robot_id)
            self.commands += 1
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
        now_s = self.now_s = self.clock_s + (k + 1) * self.period_s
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
                    seq=self.seq,
                    error_ewma_m=min(est * 1e-3, 1.0),
                    residual_rms_m=min((float(r) if np.isfinite(r) else est) * 1e-3, 1.0),
                    temperature_k=293.15 + float(out.temperature_reading_K[a]),
                    payload_kg=float(out.payload_declared_kg[a]),
                    state="producing" if not self.held[a] else "fault",
                    time_since_calibration_s=now_s - self.last_cal_s[a],
                    cell=self.cell,
                )
            )
        self.seq += 1
        self.agent.publish(records)
        self._obey(now_s)

    def close(self) -> None:
        self.agent.close()
