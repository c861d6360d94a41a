"""The elastic filter states model what lm_elastic models: the same deflected link angles from
the nominal arm's torques, with Jacobian columns that are the derivative of that model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.elastic_states import N_ELASTIC, ElasticModel
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.steered_ekf import ELASTIC_TUNING
from fleetcal.policies.elastic_kalman import build_filter
from fleetcal.policies.elasto_geometric import ElastoGeometricCalibrator
from fleetcal.policies.problem import problem_for

ROOT = Path(__file__).resolve().parents[2]


def _arm(robot: str):
    sc = "workspace_grid_ur5.yaml" if robot == "ur5" else "workspace_grid_irb120.yaml"
    sim = CellSimulation(load_scenario(ROOT / "scenarios" / "suite" / sc), 7)
    return sim, problem_for(sim, 0)


@pytest.mark.parametrize("robot", ["ur5", "irb120"])
def test_prediction_is_lm_elastics_model(robot):
    """Same geometry, compliance and backlash -> the same tool points (nominal torques from a
    base moved to the origin equal those of the mounted arm)."""
    sim, pb = _arm(robot)
    rng = np.random.default_rng(1)
    x = np.zeros(N_PARAMS)
    x[pb.identifiable] = rng.normal(0, 1e-4, len(pb.identifiable))
    c, b = rng.uniform(0, 3e-5, 6), rng.uniform(0, 3e-4, 6)
    q = np.stack(sim.validation_q[0])
    payload = 0.7 * pb.geom.robot.rated_payload
    lm = ElastoGeometricCalibrator()
    lm.reset(pb)
    lm.x, lm.c, lm.b = x, c, b
    ekf = build_filter(pb, ELASTIC_TUNING, ElasticModel([pb.geom]).prior)
    ekf.x[0] = np.concatenate([x, c, b])
    ours = ekf.predict(q[None], np.array([payload]))[0]
    np.testing.assert_allclose(ours, lm.predict(q, payload), rtol=0, atol=1e-10)


def test_elastic_columns_are_the_derivative():
    sim, pb = _arm("ur5")
    model = ElasticModel([pb.geom])
    ekf = build_filter(pb, ELASTIC_TUNING, model.prior)
    q = np.stack(sim.validation_q[0])[None, :5]
    z = np.zeros((1, N_PARAMS + N_ELASTIC))
    z[0, N_PARAMS:] = np.r_[np.full(6, 2e-5), np.full(6, 2e-4)]
    ekf.x = z.copy()
    ekf._tau = model.torques(q, np.array([1.0]))
    J, _ = ekf._jacobian(z, q)
    for k in range(N_PARAMS, N_PARAMS + N_ELASTIC):
        h = 1e-7 if k < N_PARAMS + 6 else 1e-6
        zp, zm = z.copy(), z.copy()
        zp[0, k] += h
        zm[0, k] -= h
        fd = (ekf._jacobian(zp, q)[1] - ekf._jacobian(zm, q)[1]) / (2 * h)
        np.testing.assert_allclose(J[0, :, :, k], fd[0], rtol=1e-5, atol=1e-9)
