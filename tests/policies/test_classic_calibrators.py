"""The classic calibrators: LM reaches the tracker-noise floor on geometry only, every
calibrator beats doing nothing with all effects on, and updates respect the trust region."""

import numpy as np
import pytest

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.kinematics import tool_positions
from fleetcal.cells.metrics import e_rms_mm
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.least_squares import LeastSquaresCalibrator
from fleetcal.policies.problem import problem_for

GEOMETRY_ONLY = """
effects:
  compliance: {enabled: false}
  backlash: {enabled: false}
  thermal: {enabled: false}
  wear: {enabled: false}
  repeatability: {enabled: false}
  transmission: {enabled: false}
  hardening: {enabled: false}
  bending: {enabled: false}
  registration: {enabled: false}
  gradient: {enabled: false}
cell:
  robots: [{id: r0, model: ROBOT}]
  tracker: {outlier_rate: 0.0}
"""


@pytest.mark.parametrize("robot", ["ur5", "irb120"])
def test_lm_on_50_poses_reaches_twice_the_tracker_noise(robot):
    text = (
        "name: geo\nseed: 4\niterations: 1\nposes: {program: static, count: 50, "
        "per_iteration: 50}\nvalidation: {count: 30}\n" + GEOMETRY_ONLY.replace("ROBOT", robot)
    )
    sim = CellSimulation(scenario_from_text(text), 0)
    out = sim.step()
    batch = out.batches[0][0]
    pb = problem_for(sim, 0)
    initial = e_rms_mm(
        out.validation_truth[0],
        tool_positions(sim.arms[0], 0 * pb.prior_sigma, sim.validation_q[0])[0],
    )
    assert 1.0 < initial < 8.0
    big = pb.__class__(pb.geom, pb.identifiable, np.full(39, 1.0), pb.prior_sigma, pb.meas_sigma_m)
    lm = LeastSquaresCalibrator(robust=False, prior_weight=1e-6)
    lm.reset(big)
    x = lm.update([batch])
    final = e_rms_mm(
        out.validation_truth[0], tool_positions(sim.arms[0], x, sim.validation_q[0])[0]
    )
    spec = sim.tracker.spec
    tracker_rms_mm = np.sqrt(spec.radial_um**2 + 2 * spec.transverse_um**2) * 1e-3
    assert final < 2 * tracker_rms_mm, (final, tracker_rms_mm)


@pytest.mark.parametrize("kind", ["lm", "iterative_jacobian", "ekf"])
def test_every_calibrator_beats_no_calibration(scenario_text, kind):
    loaded = scenario_from_text(scenario_text("ur5", iterations=12))
    none = run_episode(loaded, CalibratorEntry(name="none", kind="none"), 0).trace_mm[0]
    cal = run_episode(loaded, CalibratorEntry(name=kind, kind=kind), 0).trace_mm[0]
    assert none[0] == cal[0]  # paired: same world, same starting error
    assert cal[-1] < 0.3 * none[-1]
    assert cal[-1] < 0.6  # mm, all effects on


def test_trust_region_bounds_every_step(scenario_text):
    loaded = scenario_from_text(scenario_text("ur5", iterations=3))
    sim = CellSimulation(loaded, 0)
    pb = problem_for(sim, 0, trust_length_mm=0.1, trust_angle_deg=0.01)
    lm = LeastSquaresCalibrator()
    x_prev = lm.reset(pb)
    for _ in range(3):
        x = lm.update(sim.step().batches[0])
        assert np.all(np.abs(x - x_prev) <= pb.trust_region + 1e-15)
        x_prev = x


def test_paired_runs_are_reproducible(scenario_text):
    loaded = scenario_from_text(scenario_text("irb120", iterations=4))
    a = run_episode(loaded, CalibratorEntry(name="ekf", kind="ekf"), 1)
    b = run_episode(loaded, CalibratorEntry(name="ekf", kind="ekf"), 1)
    assert np.array_equal(a.trace_mm, b.trace_mm)


FAULT = """
name: fading_fault
seed: 21
iterations: 30
cell:
  robots:
    - {id: r0, model: ur5}
poses: {program: grid, per_iteration: 8, count: 64}
validation: {count: 10, iso_cycles: 2}
disturbances:
  - {type: joint_fault, start: 12, joint: 2, offset_deg: 0.1, robots: [r0]}
"""


def test_a_fading_memory_recovers_from_a_step_fault():
    """Exponential forgetting is what lets a filter with a 40-batch window follow a step
    fault: without it the pre-fault batches hold the estimate back (docs/benchmarks.md)."""
    loaded = scenario_from_text(FAULT)
    after = {}
    for kind in ("mhe_elastic", "mhe_fading"):
        res = run_episode(loaded, CalibratorEntry(name=kind, kind=kind), 0)
        after[kind] = res.trace_mm[0, 13:].mean()
    assert after["mhe_fading"] < 0.6 * after["mhe_elastic"], after


def test_forget_must_be_a_fraction_below_one():
    from fleetcal.cells.errors import ConfigError
    from fleetcal.policies.registry import make_calibrator

    with pytest.raises(ConfigError, match=r"options\.forget"):
        make_calibrator("mhe_elastic", {"forget": 1.0})
