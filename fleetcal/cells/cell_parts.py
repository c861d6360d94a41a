"""How a scenario's sections become a cell simulation's parts: the tracker, its registration,
each arm's pose region, the twin's replicas per arm, and the error of an arm that cannot
reach its region. Kept apart from cell_sim.py, which is the iteration itself."""

from __future__ import annotations

from fleetcal.cells.errors import UnbuildableWorldError
from fleetcal.cells.poses import UnreachableRegionError, default_region
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.scenario_schema import Region
from fleetcal.cells.tracker import TrackerSpec
from fleetcal.cells.unmodelled import TrackerRegistration

SLOT_STEP = 4  # twin replicas per arm come in multiples of this (twin_slots)


def twin_slots(n_meas: int, n_val: int) -> int:
    """Replicas per arm in the twin: measured + validation poses (at least the 5 ISO poses),
    rounded up to a multiple of SLOT_STEP. Replicas are independent subtrees (the spare ones
    repeat a validation pose), so the rounding changes no result; it lets worlds with a few
    more or fewer measured poses (training draws 2-8) share a compiled model."""
    need = max(n_meas + n_val, 5)
    return -(-need // SLOT_STEP) * SLOT_STEP


def unreachable(
    loaded: LoadedScenario, i: int, field: str, what: str, exc: UnreachableRegionError
) -> UnbuildableWorldError:
    """The one-line error of an arm that cannot reach `what`, naming the field to change."""
    why = f"robot '{loaded.robot_ids[i]}': {what} unreachable from its base pose and model: {exc}"
    return UnbuildableWorldError.of(loaded.doc.error(field, why))


def arm_region(loaded: LoadedScenario, i: int) -> Region:
    """Robot entry's region, else the scenario's poses.region, else the robot's workspace."""
    entry = loaded.scenario.cell.robots[i]
    return entry.region or loaded.scenario.poses.region or default_region(loaded.robots[i])


def registration_of(loaded: LoadedScenario) -> TrackerRegistration:
    """The tracker's registration drift and seating of effects.registration."""
    r = loaded.scenario.effects.registration
    return TrackerRegistration(
        translation_sigma_m=r.drift_um_per_sqrt_h * 1e-6 * r.scale,
        rotation_sigma_rad=r.drift_urad_per_sqrt_h * 1e-6 * r.scale,
        stand_alpha_per_K=r.stand_alpha_per_K * r.scale,
        seating_sigma_m=r.seating_um * 1e-6 * r.scale,
        enabled=r.enabled,
    )


def tracker_spec_of(loaded: LoadedScenario) -> TrackerSpec:
    """The tracker's datasheet figures of cell.tracker."""
    t = loaded.scenario.cell.tracker
    return TrackerSpec(
        position=t.position_m,
        radial_um=t.radial_um,
        transverse_um=t.transverse_um,
        growth_um_per_m=t.growth_um_per_m,
        outlier_rate=t.outlier_rate,
        dropout_rate=t.dropout_rate,
        delay_iterations=t.delay_iterations,
    )
