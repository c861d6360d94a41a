"""Per-arm IterationContext from a simulation step: the one definition the runner, the env
and the RL calibrator share, so a policy sees the same features wherever it runs. Temperature
and payload are readings (the lagged, noisy sensor; the declared payload), never the truth."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome

CLEARANCE_CAP_M = 2.0


def _rated_payloads(sim: CellSimulation) -> np.ndarray:
    rated = getattr(sim, "_rated_payloads", None)
    if rated is None:
        rated = np.array([max(r.rated_payload, 1e-6) for r in sim.loaded.robots])
        sim._rated_payloads = rated
    return rated


def contexts_for(sim: CellSimulation, out: IterationOutcome) -> list[IterationContext]:
    """One context per arm; array maths first, then plain floats (this runs every step)."""
    horizon = sim.loaded.scenario.iterations
    n = max(sim.n_meas, 1)
    k = out.iteration
    delivered = [sum(len(b) for b in bs if b.iteration == k) for bs in out.batches]
    lost = (1.0 - np.minimum(delivered, n) / n).tolist()
    clearance = np.fmin(out.clearance_m, CLEARANCE_CAP_M).tolist()  # inf and NaN -> cap
    temps = np.asarray(out.temperature_reading_K, float).tolist()  # the sensor, not the truth
    payload = (np.asarray(out.payload_declared_kg, float) / _rated_payloads(sim)).tolist()
    return [
        IterationContext(k, horizon, lost[a], temps[a], payload[a], clearance[a], sim.dt)
        for a in range(sim.n_arms)
    ]
