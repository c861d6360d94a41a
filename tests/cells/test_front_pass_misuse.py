"""What the front pass must not change about a cell's failures: a simulation whose twin was
released fails as before instead of stepping on a model another twin may hold, and a step
whose world raises leaves the cell's estimate and iteration as they were (not its world:
the simulation's streams have moved on, so the step is not one to retry)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation


def test_a_released_twin_is_not_stepped_on() -> None:
    sim = CellSimulation(grid_cell(1, iterations=5), 0, workspace=None)
    sim.step()
    sim.step()
    assert sim._front is not None
    sim.twin.release()
    with pytest.raises(AttributeError):
        sim.step()


class _FailingChecker:
    """A workspace checker whose third check raises."""

    def __init__(self) -> None:
        self.calls = 0

    def check(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.calls += 1
        if self.calls == 3:
            raise RuntimeError("checker failed")
        A, N = q.shape[:2]
        return np.zeros((A, N), bool), np.full((A, N), 1.0), np.zeros((A, N), bool)


def test_a_step_whose_world_raises_leaves_the_cell_as_it_was() -> None:
    cell = CalibrationCell(grid_cell(2, iterations=6), 0, _FailingChecker())
    cell.reset(0)
    actions = np.full((2, P_MAX), 0.5)
    cell.step(actions)
    x, k = cell.x.copy(), cell.iteration
    with pytest.raises(RuntimeError, match="checker failed"):
        cell.step(actions)
    assert cell.iteration == k and cell.x.tobytes() == x.tobytes()
