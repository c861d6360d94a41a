"""The twin's non-geometric truth: compliance sags under payload, backlash follows gravity,
temperature is first order, and the same seed gives bitwise the same world."""

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.effects import Backlash, FirstOrderTemperature
from fleetcal.cells.scenario_loader import scenario_from_text

ONLY_COMPLIANCE = """
effects:
  backlash: {enabled: false}
  thermal: {enabled: false}
  wear: {enabled: false}
  repeatability: {enabled: false}
"""


def test_5kg_payload_sags_ur5_tool_by_tenths_of_a_mm(scenario_text):
    sim = CellSimulation(scenario_from_text(scenario_text("ur5", ONLY_COMPLIANCE)), 0)
    q = sim.validation_q[0][None]  # (1, V, 6), arm stretched over the region
    S = sim.twin.slots
    qs = np.zeros((1, S, 6))
    qs[0, : q.shape[1]] = q[0]
    qs[0, q.shape[1] :] = q[0, 0]
    fault = np.zeros((1, 6))
    empty = sim.true_positions(qs, np.zeros((1, S)), fault)[0, : q.shape[1]]
    loaded = sim.true_positions(qs, np.full((1, S), 5.0), fault)[0, : q.shape[1]]
    shift = loaded - empty
    mean_down = -shift[:, 2].mean()
    assert 0.05e-3 < mean_down < 1.0e-3, mean_down  # a few tenths of a millimetre, downward
    assert np.all(shift[:, 2] < 0)
    assert np.abs(shift[:, 2]).mean() > np.abs(shift[:, :2]).mean()


def test_backlash_side_follows_gravity_torque():
    b = Backlash(np.full(6, 1e-3))
    off = b.offset(np.array([5.0, -5.0, 0.0, 1.0, -1.0, 2.0]))
    np.testing.assert_allclose(off[:2], [-0.5e-3, 0.5e-3])


def test_first_order_temperature_hand_worked():
    t = FirstOrderTemperature(tau_s=100.0, value_K=0.0, target_K=10.0)
    t.step(100.0)
    assert abs(t.value_K - 10.0 * (1 - np.exp(-1))) < 1e-12


def _world(text, episode):
    sim = CellSimulation(scenario_from_text(text), episode)
    out = [sim.step() for _ in range(4)]
    truths = np.stack([t.x_geometric for t in sim.truths])
    meas = [b.points for o in out for bs in o.batches for b in bs]
    val = [o.validation_truth for o in out]
    return truths, meas, val


def test_same_seed_same_world_bitwise(scenario_text):
    text = scenario_text("ur5")
    a, b = _world(text, 2), _world(text, 2)
    assert np.array_equal(a[0], b[0])
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1], strict=True))
    assert all(np.array_equal(x, y) for x, y in zip(a[2], b[2], strict=True))
    c = _world(text, 3)
    assert not np.array_equal(a[0], c[0])
