"""Thermal compensation: a calibrator fed points taken back to the reference temperature.

Two things move with temperature in a cell (docs/design.md, the thermal row; the tracker's
registration in docs/scenarios.md), and each has a reading:

- **The arm's links** grow by alpha * L * dT: every nominal length d_j, a_j and the tool
  offset by the same factor, dT being the arm's temperature (its one sensor, IterationContext
  .temperature_change_K). In the 39-parameter model that is an additive shift of the length
  slots, c(T) = alpha T n with n the nominal lengths: a batch read at T holds the points of
  x_ref + c(T). This is geometry: the estimate reported at the current reading is
  x_ref + c(T_now).
- **The tracker's stand** grows by alpha_stand * height * dT_air along z, with the air
  around it (the tracker's weather station, IterationContext.air_temperature_K). This is the
  measuring frame, not the arm: the points are corrected and the estimate is not.

A point is taken back by p - J c(T) - stand(T_air) (first order in c: tenths of a millimetre
on a metre-long arm, so the neglected term is nanometres). The wrapped filter estimates x_ref
from those and never has to track a thermal ramp: its memory can stay long while the
geometry moves, where a ramp otherwise costs every memory length (docs/benchmarks.md,
thermal ramps). The coefficients are the materials' (aluminium links, a steel stand): facts
a user declares, not fits. The links heating unequally (the temperature gradient) and the
lag of the sensors stay for the filter to absorb.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.identifiability import stacked_jacobian
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS
from fleetcal.policies.base import CalibrationProblem

ALUMINIUM_PER_K = 23e-6
STEEL_PER_K = 11.5e-6
DEFAULT_TRACKER_HEIGHT_M = 1.0  # TrackerSpec's default position z


def nominal_lengths(geom: ArmGeometry) -> np.ndarray:
    """(39,) the nominal lengths in their error slots: d_j, a_j and the tool offset."""
    rb = geom.robot
    n = np.zeros(N_PARAMS)
    for j in range(N_JOINTS):
        n[5 * j + 1] = rb.d[j]
        n[5 * j + 2] = rb.a[j]
    n[36:39] = rb.tool_point
    return n


@dataclass
class Readings:
    """The two temperatures above nominal a batch was read at."""

    arm_K: float = 0.0
    air_K: float = 0.0

    @staticmethod
    def of(ctx: IterationContext | None) -> Readings:
        if ctx is None:
            return Readings()
        return Readings(float(ctx.temperature_change_K), float(ctx.air_temperature_K))


class ThermalCompensation:
    """One arm's shifts and point transform (module docstring); remembers the readings of
    every iteration so that a delayed batch is taken back at the temperatures it was read at."""

    def __init__(
        self,
        geom: ArmGeometry,
        tracker_height_m: float = DEFAULT_TRACKER_HEIGHT_M,
        alpha_per_K: float = ALUMINIUM_PER_K,
        stand_alpha_per_K: float = STEEL_PER_K,
    ) -> None:
        self.geom = geom
        self.per_K = alpha_per_K * nominal_lengths(geom)
        self.stand_per_K = stand_alpha_per_K * float(tracker_height_m)
        self.now = Readings()  # the latest readings: batches are taken back with them
        self.reported = Readings()  # those of the estimate last reported: predictions use them
        self._by_iteration: dict[int, Readings] = {}

    def observe(self, ctx: IterationContext | None) -> None:
        """This iteration's readings (call once per iteration, before its batches)."""
        self.now = Readings.of(ctx)
        if ctx is not None:
            self._by_iteration[ctx.iteration] = self.now

    def shift(self, reading: Readings | None = None) -> np.ndarray:
        """(39,) the geometry's thermal shift c at a reading (default: now)."""
        return self.per_K * (self.now if reading is None else reading).arm_K

    def to_reference(
        self, batches: list[MeasurementBatch], x_ref: np.ndarray
    ) -> list[MeasurementBatch]:
        """The batches' points at the reference temperatures, linearised at x_ref."""
        out = []
        for b in batches:
            at = self._by_iteration.get(b.iteration, self.now)
            if len(b) == 0 or (at.arm_K == 0.0 and at.air_K == 0.0):
                out.append(b)
                continue
            J = stacked_jacobian(self.geom, x_ref, b.q)
            moved = (J @ self.shift(at)).reshape(-1, 3)
            moved[:, 2] += self.stand_per_K * at.air_K
            out.append(MeasurementBatch(b.iteration, b.q, b.points - moved))
        return out

    def report(self, x_ref: np.ndarray) -> np.ndarray:
        """The estimate at the current arm reading (and predictions from now on)."""
        self.reported = self.now
        return x_ref + self.shift()

    def points_now(self, ref_points: np.ndarray, x_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Tool points (N, 3) at the last reported estimate's reading from the reference
        model's: between a batch's readings and the update the estimate stays what it was
        (before the first update, the nominal model)."""
        if self.reported.arm_K == 0.0:
            return ref_points
        J = stacked_jacobian(self.geom, x_ref, q)
        return ref_points + (J @ self.shift(self.reported)).reshape(-1, 3)


def compensation_for(problem: CalibrationProblem, enabled: bool) -> ThermalCompensation | None:
    """The problem's compensation (its tracker's height), or None when off."""
    if not enabled:
        return None
    height = problem.tracker.position[2] if problem.tracker is not None else None
    return ThermalCompensation(
        problem.geom, DEFAULT_TRACKER_HEIGHT_M if height is None else float(height)
    )
