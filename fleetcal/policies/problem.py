"""Build each arm's CalibrationProblem from what the cell legitimately tells a calibrator:
the nominal model, the planned poses, tracker and repeatability datasheet figures."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.identifiability import identifiable_subset
from fleetcal.policies.base import CalibrationProblem


def datasheet_sigma_m(sim: CellSimulation, arm: int) -> float:
    """Per-axis measurement sigma from the tracker's transverse figure and repeatability."""
    spec = sim.tracker.spec
    return float(np.hypot(spec.transverse_um * 1e-6, sim.loaded.robots[arm].repeatability / 3.6))


def problem_for(
    sim: CellSimulation,
    arm: int,
    hayati: bool | None = None,
    trust_length_mm: float = 2.0,
    trust_angle_deg: float = 0.25,
) -> CalibrationProblem:
    geom = sim.arms[arm]
    use_beta = sim.loaded.scenario.hayati if hayati is None else hayati
    idx = identifiable_subset(geom, sim.programs[arm].identification_poses(), use_beta)
    return CalibrationProblem(
        geom=geom,
        identifiable=idx,
        trust_region=CalibrationProblem.default_trust(trust_length_mm, trust_angle_deg),
        prior_sigma=CalibrationProblem.default_prior(),
        meas_sigma_m=datasheet_sigma_m(sim, arm),
        tracker=sim.tracker.spec,
        scatter_sigma_m=sim.loaded.robots[arm].repeatability / 3.6,
    )
