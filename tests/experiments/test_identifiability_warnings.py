"""A program that identifies fewer parameters than a spread of poses is named before the run:
its final error is then not model error alone."""

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.experiments.identifiability_warnings import underdetermined_warnings

TEXT = """name: ident
episodes: 1
iterations: 3
cell:
  robots: [{{id: r0, model: ur5}}]
poses: {poses}
calibrators: [{{name: lm, kind: lm}}]
"""


def _warnings(poses: str) -> list[str]:
    return underdetermined_warnings(CellSimulation(scenario_from_text(TEXT.format(poses=poses)), 0))


def test_four_static_points_are_named():
    (line,) = _warnings("{program: static, count: 4, per_iteration: 4}")
    assert line.startswith("robot 'r0': its poses (static, count 4) identify 12 of the 27 "), line


def test_a_grid_identifies_all_and_says_nothing():
    assert _warnings("{program: grid, count: 64, per_iteration: 8}") == []


def test_a_region_too_small_for_a_spread_is_not_judged():
    region = "region: {center_m: [0.4, 0, 0.3], size_m: [0.1, 0.1, 0.1]}"
    poses = f"{{program: static, count: 8, per_iteration: 4, {region}}}"
    text = TEXT.format(poses=poses) + "validation: {count: 10, extrapolation_count: 0}\n"
    assert underdetermined_warnings(CellSimulation(scenario_from_text(text), 0)) == []
