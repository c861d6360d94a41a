"""Values that are valid physics but not a robot or a cell anyone runs: warned of before a
run, not refused (docs/scenarios.md). Each bound sits an order of magnitude or more past
the catalogue values it names, so a shipped scenario or arm never trips one."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.cell_parts import arm_region
from fleetcal.cells.robot import Robot
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.unmodelled import LinkBending

G = 9.81
# Links: aluminium 70 GPa, steel 200, carbon fibre 70-230, cast iron 100-170, tungsten
# carbide 600; below 10 GPa is a polymer, not a structural link.
MODULUS_GPA = (10.0, 700.0)
# Reducers: Harmonic Drive CSF/CSG and Nabtesco RV are rated about 1 arcmin peak to peak.
TRANSMISSION_ARCMIN = 10.0
WEAR_DEG_PER_SQRT_H = 0.1  # 30x the default 0.003: millimetres of drift within an hour
DRIFT_UM_PER_SQRT_H = 1000.0  # a tracker registration that walks 1 mm an hour
# The crude sag estimate below gives 0.5-1.4 mm for the shipped arms.
SAG_MM = 20.0
SAG_LIMIT_MM = 1000.0  # past a metre the estimate itself says nothing
BASE_CLEARANCE_M = 0.25  # a tracker head nearer a base than this stands in the arm's column


def joint2_sag_mm(robot: Robot) -> float:
    """A rough bound of the shoulder's sag at full reach: the links' and the rated payload's
    weight at half the reach, over joint 2's stiffness, times the reach."""
    reach = float(np.sum(np.abs(robot.a)) + np.sum(np.abs(robot.d[1:])))
    torque = G * (float(robot.link_masses.sum()) + robot.rated_payload) * reach / 2
    return torque / float(robot.stiffness[1]) * reach * 1e3


def robot_warnings(label: str, robot: Robot) -> list[str]:
    """An arm so soft or heavy that it sags by centimetres under its own weight."""
    sag = joint2_sag_mm(robot)
    if sag <= SAG_MM:
        return []
    said = f"{sag:.0f} mm" if sag < SAG_LIMIT_MM else "more than a metre"
    return [
        f"robot {label}: its link_masses_kg and joint_stiffness_nm_per_rad let the shoulder sag "
        f"by about {said} at full reach (the shipped arms: about 1 mm); check the robot file's "
        "units (kg, N m per rad)"
    ]


def effect_warnings(loaded: LoadedScenario) -> list[str]:
    """Effects set far past any catalogue value; each line names the key."""
    fx = loaded.scenario.effects
    out = []
    if fx.bending.enabled:
        lo, hi = MODULUS_GPA
        if not lo <= fx.bending.youngs_modulus_GPa <= hi:
            out.append(
                f"effects.bending.youngs_modulus_GPa {fx.bending.youngs_modulus_GPa:g} is outside "
                f"the {lo:g}-{hi:g} GPa of structural metals and composites (aluminium 70, "
                "steel 200): the links bend like no robot's"
            )
        bending = [  # the links long enough to bend (LinkBending.MIN_LENGTH_M)
            r.link_radii[np.hypot(r.a, r.d) >= LinkBending.MIN_LENGTH_M] for r in loaded.robots
        ]
        radii = np.concatenate(bending) if bending else np.zeros(0)
        thinnest = float(radii.min()) * 1e3 if radii.size else np.inf
        if fx.bending.wall_mm >= thinnest:
            out.append(
                f"effects.bending.wall_mm {fx.bending.wall_mm:g} is not less than the thinnest "
                f"bending link's radius ({thinnest:g} mm): those links bend as solid bars"
            )
    if fx.transmission.enabled and fx.transmission.accuracy_arcmin > TRANSMISSION_ARCMIN:
        out.append(
            f"effects.transmission.accuracy_arcmin {fx.transmission.accuracy_arcmin:g} is past "
            f"{TRANSMISSION_ARCMIN:g}: robot reducers are rated about 1 arcmin"
        )
    if fx.wear.enabled and fx.wear.offset_deg_per_sqrt_h > WEAR_DEG_PER_SQRT_H:
        out.append(
            f"effects.wear.offset_deg_per_sqrt_h {fx.wear.offset_deg_per_sqrt_h:g} is past "
            f"{WEAR_DEG_PER_SQRT_H:g} (default 0.003): the joints drift by degrees within hours"
        )
    reg = fx.registration
    if reg.enabled and reg.drift_um_per_sqrt_h > DRIFT_UM_PER_SQRT_H:
        out.append(
            f"effects.registration.drift_um_per_sqrt_h {reg.drift_um_per_sqrt_h:g} is past "
            f"{DRIFT_UM_PER_SQRT_H:g} (default 5): the tracker's frame walks millimetres an hour"
        )
    return out


def tracker_warnings(loaded: LoadedScenario) -> list[str]:
    """A tracker head inside an arm's measurement box or at its base: the cell's collision
    check never tests the tracker, so the arm would run through it without a word."""
    where = np.asarray(loaded.scenario.cell.tracker.position_m, float)
    shown = "[" + ", ".join(f"{v:g}" for v in where) + "]"
    out = []
    for i, geom in enumerate(loaded.arms):
        rid = loaded.robot_ids[i]
        local = geom.base_rotation.T @ (where - geom.base_position)
        region = arm_region(loaded, i)
        centre, half = np.asarray(region.center_m), np.asarray(region.size_m) / 2
        if (np.abs(local - centre) <= half).all():
            why = f"lies inside the measurement box of robot {rid!r}: the arm would strike it"
        elif float(np.linalg.norm(local)) < BASE_CLEARANCE_M:
            why = f"lies {np.linalg.norm(local):.2f} m from the base of robot {rid!r}, in the arm"
        else:
            continue
        out.append(
            f"cell.tracker.position_m {shown} {why}; a tracker stands a metre or more outside "
            "the arms' reach"
        )
    return out


def plausibility_warnings(loaded: LoadedScenario) -> list[str]:
    """Every warning of this module for a loaded scenario, one line each."""
    out = effect_warnings(loaded) + tracker_warnings(loaded)
    users: dict[str, list[str]] = {}
    for entry in loaded.scenario.cell.robots:
        users.setdefault(entry.model, []).append(entry.id)
    for model, ids in users.items():
        label = f"{', '.join(repr(i) for i in ids)} ({model})"
        out += robot_warnings(label, loaded.robots[loaded.robot_ids.index(ids[0])])
    return out
