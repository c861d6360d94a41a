"""The least-squares calibrators walk the kinematic chain once per point scipy evaluates: a
trial point asks for the residual only, and the Jacobian at an accepted point reuses the
chain its residual walked (they had computed the Jacobian at every trial point, twice).
MINPACK's `lm` (robust: false) may come back to a point it left, which walks it again."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import kinematics
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.policies import elasto_geometric, least_squares
from fleetcal.policies.elasto_geometric import ElastoGeometricCalibrator
from fleetcal.policies.least_squares import LeastSquaresCalibrator
from fleetcal.policies.problem import problem_for

SCENARIO = (
    "name: walks\nseed: 3\niterations: 3\nposes: {program: grid, count: 27, per_iteration: 8}\n"
    "validation: {count: 8}\ncell:\n  robots: [{id: r0, model: ur5}]\n"
)


@pytest.mark.parametrize(
    ("module", "make", "revisits"),
    [
        (least_squares, lambda: LeastSquaresCalibrator(), False),
        (least_squares, lambda: LeastSquaresCalibrator(robust=False), True),
        (elasto_geometric, lambda: ElastoGeometricCalibrator(), False),
    ],
    ids=["lm", "lm-minpack", "lm_elastic"],
)
def test_each_point_walks_the_chain_once(monkeypatch, module, make, revisits) -> None:
    sim = CellSimulation(scenario_from_text(SCENARIO), 0)
    cal = make()
    cal.reset(problem_for(sim, 0))
    points: list[bytes] = []
    jacobians = 0

    def counted_chain(geom, x, q, *a, **k):
        points.append(np.asarray(x, float).tobytes() + np.asarray(q, float).tobytes())
        return kinematics.chain(geom, x, q, *a, **k)

    def counted_jacobian(*a, **k):
        nonlocal jacobians
        jacobians += 1
        return kinematics.chain_jacobian(*a, **k)

    monkeypatch.setattr(module, "chain", counted_chain)
    monkeypatch.setattr(module, "chain_jacobian", counted_jacobian, raising=False)
    if module is least_squares:  # its Jacobian is the problem's
        from fleetcal.policies import base

        monkeypatch.setattr(base, "chain_jacobian", counted_jacobian)
    for _ in range(3):
        cal.update(sim.step().batches[0])
    assert len(points) > jacobians > 0  # trial points asked for no Jacobian
    if not revisits:
        assert len(set(points)) == len(points)  # no point's chain walked twice
