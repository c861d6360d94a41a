"""Synthetic work cells of any size, for benchmarks and tests: N arms on a floor grid.

Real cells come from scenario files; scaling studies need the same cell at 1, 2, 4 ... 64
arms, with neighbours close enough that the shared workspace matters (reaches overlap, so
some poses collide and some sight lines are blocked) and every truth effect on.
"""

from __future__ import annotations

import math

from fleetcal.cells.scenario_loader import LoadedScenario, scenario_from_text


def grid_cell_text(
    n_robots: int,
    spacing_m: float = 1.3,
    model: str = "ur5",
    iterations: int = 40,
    per_iteration: int = 8,
    pose_count: int = 27,
    validation: int = 8,
    program: str = "grid",
    seed: int = 11,
    tracker_m: tuple[float, float, float] | None = None,
    extra: str = "",
) -> str:
    """Scenario YAML: arms r0..r{n-1} in rows of ceil(sqrt(n)) along x, all facing +x, the
    tracker above the front edge of the grid (or at tracker_m), the default effects."""
    cols = max(1, math.ceil(math.sqrt(n_robots)))
    rows = math.ceil(n_robots / cols)
    lines = [
        f"    - {{id: r{i}, model: {model}, base: {{position_m: "
        f"[{(i % cols) * spacing_m:.3f}, {(i // cols) * spacing_m:.3f}, 0.0]}}}}"
        for i in range(n_robots)
    ]
    tracker = tracker_m or (((cols - 1) * spacing_m) / 2 + 0.5, -1.5, 2.0 + 0.1 * rows)
    return (
        f"name: grid_cell_{n_robots}\nseed: {seed}\nepisodes: 1\niterations: {iterations}\n"
        "cell:\n  robots:\n" + "\n".join(lines) + "\n"
        f"  tracker: {{position_m: [{tracker[0]:.3f}, {tracker[1]:.3f}, {tracker[2]:.3f}]}}\n"
        f"poses: {{program: {program}, count: {pose_count}, per_iteration: {per_iteration}}}\n"
        f"validation: {{count: {validation}, iso_cycles: 2}}\n"
        "calibrators: [{name: lm, kind: lm}]\n" + extra
    )


def grid_cell(n_robots: int, **kwargs) -> LoadedScenario:
    """grid_cell_text, loaded."""
    return scenario_from_text(grid_cell_text(n_robots, **kwargs))
