"""Per-arm IterationContext from a simulation step: the one definition the runner, the env
and the RL calibrator share, so a policy sees the same features wherever it runs."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome

CLEARANCE_CAP_M = 2.0


def contexts_for(sim: CellSimulation, out: IterationOutcome) -> list[IterationContext]:
    horizon = sim.loaded.scenario.iterations
    n = max(sim.n_meas, 1)
    ctxs = []
    for a in range(sim.n_arms):
        delivered = sum(len(b) for b in out.batches[a] if b.iteration == out.iteration)
        rated = max(sim.loaded.robots[a].rated_payload, 1e-6)
        clearance = float(out.clearance_m[a])
        ctxs.append(
            IterationContext(
                iteration=out.iteration,
                horizon=horizon,
                period_s=sim.dt,
                lost_fraction=1.0 - min(delivered, n) / n,
                temperature_change_K=float(out.temperature_K[a]),
                payload_fraction=float(out.conditions.payload_kg[a]) / rated,
                clearance_m=min(clearance, CLEARANCE_CAP_M)
                if np.isfinite(clearance)
                else CLEARANCE_CAP_M,
            )
        )
    return ctxs
