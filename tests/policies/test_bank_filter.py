"""The bank's members as rows of one filter are the separate filters, bit for bit, through
dropouts (batches of changing size), outliers and the window filling and sliding."""

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.policies.bank_filter import BankFilter
from fleetcal.policies.elastic_kalman import FadingMovingHorizonCalibrator
from fleetcal.policies.memory_bank import BANK_FORGETS
from fleetcal.policies.problem import problem_for


def test_rows_equal_separate_filters_bitwise():
    loaded = load_scenario("scenarios/suite/sensor_dropout_ur5.yaml")
    loaded = with_overrides(loaded, iterations=50)  # past the 40-batch window
    sim = CellSimulation(loaded, 3)
    problem = problem_for(sim, 0)
    members = [FadingMovingHorizonCalibrator(forget=f) for f in BANK_FORGETS]
    for m in members:
        m.reset(problem)
    bank = BankFilter(problem, BANK_FORGETS, members[0].tuning, members[0].prior)
    sizes = set()
    for _ in range(loaded.scenario.iterations):
        out = sim.step()
        ctx = contexts_for(sim, out)[0]
        sizes.add(sum(len(b) for b in out.batches[0]))
        for m in members:
            m.update(out.batches[0], ctx)
        bank.update(out.batches[0], ctx)
        payload = float(out.payload_declared_kg[0])
        together = bank.predict_all(sim.validation_q[0], payload)
        for j, m in enumerate(members):
            assert np.array_equal(bank.x[j], m.x)
            alone = m.predict(sim.validation_q[0], payload)
            assert np.array_equal(bank.predict(j, sim.validation_q[0], payload), alone)
            assert np.array_equal(together[j], alone)
    assert len(sizes) > 2  # the dropouts made batches of several sizes
    assert len({bank.x[j].tobytes() for j in range(bank.rows)}) == bank.rows
