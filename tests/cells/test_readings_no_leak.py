"""Calibrators and policies see readings, never the truth: perturbing truth-only quantities
leaves every calibrator input (contexts, problem) bitwise unchanged while the world changes."""

import dataclasses

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.readings import PayloadTruth, TemperatureSensor
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.policies.problem import problem_for

EXTRA = "disturbances:\n  - {type: payload_change, start: 1, payload_kg: 2.0}\n"


def _perturb_truth(sim: CellSimulation) -> None:
    t = sim.truths[0]
    t.payload = PayloadTruth(0.3, np.array([0.02, -0.01, 0.03]))
    t.x_geometric = t.x_geometric * 1.5
    for link in t.gradient.links:
        link.target_K *= 2.0
    t.transmission = dataclasses.replace(t.transmission, amplitude=t.transmission.amplitude * 3)
    sim._write_payload_truth()


def _inputs(sim: CellSimulation, steps: int):
    pb = problem_for(sim, 0)
    ctx, val = [], []
    for _ in range(steps):
        out = sim.step()
        ctx.append(contexts_for(sim, out))
        val.append(out.validation_truth)
    return pb, ctx, val


def test_truth_only_perturbation_leaves_calibrator_inputs_bitwise_unchanged(scenario_text):
    loaded = scenario_from_text(scenario_text("ur5", EXTRA))
    a, b = CellSimulation(loaded, 0), CellSimulation(loaded, 0)
    _perturb_truth(b)
    pa, ca, va = _inputs(a, 4)
    pb, cb, vb = _inputs(b, 4)
    assert ca == cb  # frozen dataclasses of floats: exact equality
    assert np.array_equal(pa.identifiable, pb.identifiable)
    assert pa.meas_sigma_m == pb.meas_sigma_m
    assert np.array_equal(pa.prior_sigma, pb.prior_sigma)
    assert not np.allclose(va[-1], vb[-1], atol=1e-5)  # the perturbation did move the truth
    assert ca[-1][0].payload_fraction == 2.0 / loaded.robots[0].rated_payload


def test_temperature_reading_lags_and_is_noisy_not_the_truth(scenario_text):
    sim = CellSimulation(scenario_from_text(scenario_text("ur5")), 0)
    outs = [sim.step() for _ in range(3)]
    truth = np.array([o.temperature_K[0] for o in outs])
    read = np.array([o.temperature_reading_K[0] for o in outs])
    assert not np.array_equal(truth, read)
    s = TemperatureSensor(lag_s=60.0, bias_K=0.0, noise_K=0.0)
    assert abs(s.read(10.0, 60.0, 0.0) - 10.0 * (1 - np.exp(-1))) < 1e-12
    exact = TemperatureSensor(lag_s=0.0, bias_K=0.0, noise_K=0.0)
    assert exact.read(3.0, 60.0, 1.0) == 3.0


def test_true_payload_differs_from_the_declared_one(scenario_text):
    sim = CellSimulation(scenario_from_text(scenario_text("ur5")), 0)
    p = sim.truths[0].payload
    assert p.mass_error != 0.0 and np.any(p.com_offset_m != 0.0)
    np.testing.assert_allclose(p.true_mass(np.array([2.0])), 2.0 * (1 + p.mass_error))


def test_the_trackers_weather_station_reads_the_air_and_moves_no_other_stream(scenario_text):
    """The air reading follows a +10 K ambient ramp (lagged, noisy, one per cell), and its
    draws come from a seed child of their own: with its noise off every other reading, the
    batches and the truth stay bitwise the same."""
    ramp = "disturbances:\n  - {type: thermal_ramp, start: 0, delta_K: 10.0}\n"
    quiet = ramp + "readings: {air_temperature_noise_K: 0.0}\n"
    a = CellSimulation(scenario_from_text(scenario_text("ur5", ramp)), 0)
    b = CellSimulation(scenario_from_text(scenario_text("ur5", quiet)), 0)
    airs = []
    for _ in range(30):
        oa, ob = a.step(), b.step()
        airs.append((oa.air_temperature_reading_K, ob.air_temperature_reading_K, a.ambient.value_K))
        assert np.array_equal(oa.batches[0][0].points, ob.batches[0][0].points)
        assert np.array_equal(oa.temperature_reading_K, ob.temperature_reading_K)
        assert np.array_equal(oa.validation_truth, ob.validation_truth)
    noisy, clean, ambient = np.array(airs).T
    assert not np.array_equal(noisy, clean)
    assert np.abs(noisy - clean).max() < 1.0  # 0.1 K noise
    assert clean[-1] > 5.0 and abs(clean[-1] - ambient[-1]) < 1.0  # lagged, not the truth
    assert contexts_for(a, oa)[0].air_temperature_K == oa.air_temperature_reading_K
