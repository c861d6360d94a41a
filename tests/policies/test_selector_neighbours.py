"""The neighbour ablation: a selector fitted with the cell neighbours' block at zero reads
it as zero wherever it is deployed, so its comparison with the shipped one is that block's
worth and nothing else."""

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.policies.bank_selector import (
    BankSelectorCalibrator,
    bank_episode,
    save_selector,
    without_neighbours,
)
from fleetcal.policies.memory_bank import FEATURE_DIM, NEIGHBOUR_COLUMNS
from fleetcal.policies.problem import problem_for
from fleetcal.policies.selector_nets import Standardiser, net_for

TWO_ARMS = """
name: two_arms
seed: 4
iterations: 4
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.5, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.5, 0.0]}}
poses: {program: grid, per_iteration: 6, count: 27}
validation: {count: 5, iso_cycles: 2}
"""


def test_without_neighbours_zeroes_that_block_only():
    X, cost = bank_episode(scenario_from_text(TWO_ARMS), 0)
    assert np.count_nonzero(X[..., NEIGHBOUR_COLUMNS]) > 0  # a cell's arms do see theirs
    ((Z, cost_z),) = without_neighbours([(X, cost)])
    assert not Z[..., NEIGHBOUR_COLUMNS].any()
    keep = np.ones(FEATURE_DIM, bool)
    keep[NEIGHBOUR_COLUMNS] = False
    assert np.array_equal(Z[..., keep], X[..., keep]) and cost_z is cost


def _features(path) -> np.ndarray:
    loaded = scenario_from_text(TWO_ARMS)
    sim = CellSimulation(loaded, 0)
    cals = [BankSelectorCalibrator(str(path)) for _ in range(2)]
    for a, c in enumerate(cals):
        c.reset(problem_for(sim, a))
    seen = []
    for _ in range(3):
        out = sim.step()
        ctxs = contexts_for(sim, out)
        cals[0].observe_cell(cals, out.batches, ctxs)
        for a, c in enumerate(cals):
            c.update(out.batches[a], ctxs[a])
        seen.append([c.features for c in cals])
    return np.asarray(seen)


def test_a_file_fitted_without_neighbours_reads_them_as_zero(tmp_path):
    st = Standardiser(np.zeros(FEATURE_DIM, np.float32), np.ones(FEATURE_DIM, np.float32))
    paths = {}
    for neighbours in (True, False):
        meta = {"config": {"thermal": True, "objective": "blend", "neighbours": neighbours}}
        path = tmp_path / f"n{int(neighbours)}.pt"
        paths[neighbours] = save_selector(net_for("gru", 8), st, path, meta)
    with_block, without = _features(paths[True]), _features(paths[False])
    assert np.count_nonzero(with_block[..., NEIGHBOUR_COLUMNS]) > 0
    assert not without[..., NEIGHBOUR_COLUMNS].any()
    keep = np.ones(FEATURE_DIM, bool)
    keep[NEIGHBOUR_COLUMNS] = False
    np.testing.assert_array_equal(with_block[..., keep], without[..., keep])
