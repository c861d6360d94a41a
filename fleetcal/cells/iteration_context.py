"""Per-arm IterationContext from a simulation step: the one definition the runner, the env
and the RL calibrator share, so a policy sees the same features wherever it runs. Temperature
and payload are readings (the lagged, noisy sensor; the declared payload), never the truth."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation, IterationOutcome
from fleetcal.cells.mdp_kernels import context_rows

CLEARANCE_CAP_M = 2.0


@dataclass(frozen=True)
class ContextColumns:
    """Every arm's IterationContext as columns (A,): what a cell step needs, without one
    object per arm (`contexts()` builds those when someone asks)."""

    iteration: int
    horizon: int
    lost_fraction: np.ndarray
    temperature_change_K: np.ndarray
    payload_fraction: np.ndarray
    clearance_m: np.ndarray
    period_s: float
    air_temperature_K: float = 0.0  # the tracker's weather station (one per cell)

    def contexts(self) -> list[IterationContext]:
        k, h, dt = self.iteration, self.horizon, self.period_s
        cols = zip(
            self.lost_fraction.tolist(),
            self.temperature_change_K.tolist(),
            self.payload_fraction.tolist(),
            self.clearance_m.tolist(),
            strict=True,
        )
        air = self.air_temperature_K
        return [IterationContext(k, h, lo, t, p, c, dt, air) for lo, t, p, c in cols]

    def at_iteration(self, iteration: int) -> ContextColumns:
        return replace(self, iteration=iteration)


def _rated_payloads(sim: CellSimulation) -> np.ndarray:
    rated = getattr(sim, "_rated_payloads", None)
    if rated is None:
        rated = np.array([max(r.rated_payload, 1e-6) for r in sim.loaded.robots])
        sim._rated_payloads = rated
    return rated


def context_columns(sim: CellSimulation, out: IterationOutcome) -> ContextColumns:
    """Every arm's context of iteration out.iteration, as arrays."""
    n = max(sim.n_meas, 1)
    k = out.iteration
    if out.fresh is not None:
        delivered = out.fresh[3]
    else:
        delivered = np.array([sum(len(b) for b in bs if b.iteration == k) for bs in out.batches])
    # One kernel for the three columns numpy took seven calls for (bitwise the same).
    lost, payload, clearance = context_rows(
        np.ascontiguousarray(delivered, dtype=np.int64), n,
        np.ascontiguousarray(out.payload_declared_kg, dtype=float), _rated_payloads(sim),
        np.ascontiguousarray(out.clearance_m, dtype=float), CLEARANCE_CAP_M,
    )  # fmt: skip
    return ContextColumns(
        iteration=k,
        horizon=sim.loaded.scenario.iterations,
        lost_fraction=lost,
        temperature_change_K=np.asarray(out.temperature_reading_K, float),  # the sensor
        payload_fraction=payload,
        clearance_m=clearance,  # inf and NaN -> cap
        period_s=sim.dt,
        air_temperature_K=out.air_temperature_reading_K,
    )


def contexts_for(sim: CellSimulation, out: IterationOutcome) -> list[IterationContext]:
    """One context per arm."""
    return context_columns(sim, out).contexts()
