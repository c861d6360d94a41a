"""What one simulation iteration hands out: the readings that arrived (MeasurementBatch), the
iteration's whole outcome (IterationOutcome), and what the workspace check must answer
(WorkspaceChecker). Plain data, apart from CellSimulation (cell_sim.py), which makes them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from fleetcal.cells.disturbances import Conditions


class WorkspaceChecker(Protocol):
    """Collision and line-of-sight checks (the FCL world implements this)."""

    def check(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For joints q (A, N, 6): (collides (A, N), clearance_m (A, N), occluded (A, N))."""
        ...


@dataclass
class MeasurementBatch:
    """What a calibrator receives: encoder angles and tracker points that arrived."""

    iteration: int
    q: np.ndarray  # (n, 6)
    points: np.ndarray  # (n, 3)

    def __len__(self) -> int:
        return len(self.q)


@dataclass
class IterationOutcome:
    iteration: int
    batches: list[list[MeasurementBatch]]  # per arm, batches delivered this iteration
    validation_truth: np.ndarray  # (A, V, 3)
    conditions: Conditions
    temperature_K: np.ndarray  # (A,) ambient + motor, TRUE (state() and reports only)
    skipped_collision: np.ndarray  # (A,)
    lost_occlusion: np.ndarray  # (A,)
    lost_tracker: np.ndarray  # (A,)
    clearance_m: np.ndarray  # (A,) minimum over this iteration's poses
    temperature_reading_K: np.ndarray  # (A,) what the arm's one sensor says (noise, lag, bias)
    payload_declared_kg: np.ndarray  # (A,) what the operator declared (truth differs)
    info: dict = field(default_factory=dict)
    # Where each arm's one batch is this iteration's readings (no delay anywhere): those
    # readings padded as cell_batch_mdp.pad_batches would pad the batches (q, points, weight)
    # and the counts (A,); the batches are views into them. None otherwise.
    fresh: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    air_temperature_reading_K: float = 0.0  # the tracker's weather station (noise, lag)
