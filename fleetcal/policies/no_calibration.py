"""The do-nothing reference: the nominal model forever (shows what drift costs)."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.policies.base import Calibrator


class NoCalibration(Calibrator):
    name = "none"

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        return self.x.copy()
