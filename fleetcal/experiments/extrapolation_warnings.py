"""An arm with no extrapolation poses: `extrapolation_mm` is then missing (`-` in the
tables) for every calibrator, which reads like a failure of the run unless it was said before
it started. Episode 0's draw stands for every episode: whether the shell between the region
and region x scale holds reachable poses depends on the arm and the boxes, not on the seed."""

from __future__ import annotations

from fleetcal.cells.cell_sim import CellSimulation


def missing_extrapolation_warnings(sim: CellSimulation) -> list[str]:
    """One line per arm that asked for extrapolation poses and got none."""
    spec = sim.loaded.scenario.validation
    if spec.extrapolation_count == 0:
        return []
    return [
        f"robot {rid!r}: none of the {spec.extrapolation_count} extrapolation poses fits "
        f"(outside its region, inside region x {spec.extrapolation_scale:g}, within reach): "
        "extrapolation_mm is reported as missing; give a larger region or "
        "validation.extrapolation_scale, or validation.extrapolation_count: 0 to skip it"
        for rid, q in zip(sim.loaded.robot_ids, sim.extrapolation_q, strict=True)
        if len(q) == 0
    ]
