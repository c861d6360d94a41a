"""A pose program that identifies fewer parameters than a spread of poses over its region
would: the parameters it leaves out keep their nominal error, which `final` includes and the
CRB (taken over the identified parameters) does not, so final/CRB is then no longer model
error alone. Said before the run, once per robot."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.identifiability import identifiable_subset
from fleetcal.cells.poses import UnreachableRegionError, sample_in_region

SPREAD_POSES = 64  # a spread of poses over the region: what a grid program would measure


def underdetermined_warnings(sim: CellSimulation) -> list[str]:
    """One line per arm whose program identifies fewer parameters than SPREAD_POSES poses
    sampled over its region (a fixed seed: the same answer every run)."""
    out = []
    rng = np.random.default_rng(0)
    sc = sim.loaded.scenario
    for a, (geom, prog) in enumerate(zip(sim.arms, sim.programs, strict=True)):
        got = len(identifiable_subset(geom, prog.identification_poses()))
        try:
            spread = sample_in_region(geom, sim.regions[a], SPREAD_POSES, rng)
        except UnreachableRegionError:  # a small region holds fewer: no spread to judge by
            continue
        full = len(identifiable_subset(geom, spread))
        if got < full:
            rid = sim.loaded.robot_ids[a]
            out.append(
                f"robot {rid!r}: its poses ({sc.poses.program}, count {sc.poses.count}) identify "
                f"{got} of the {full} parameters a spread of poses over its region would; the "
                "others keep their nominal error, which final includes and CRB does not"
            )
    return out
