"""The information limit: the tracker covariance is anisotropic and grows with distance, the
bound shrinks as 1/sqrt(n) with repeated poses, LM on a geometry-only twin sits within about
1.2x of the error the bound predicts, and the extrapolation poses lie outside the region."""

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.information import information_limit, point_covariances
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import UNMODELLED, CalibratorEntry
from fleetcal.cells.tracker import TrackerSpec
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.recorded_world import information_limits
from fleetcal.policies.problem import problem_for

OFF = ("compliance", "backlash", "thermal", "wear", "repeatability", *UNMODELLED)
GEOMETRY_ONLY = (
    "name: geo\nseed: 5\nepisodes: 1\niterations: 40\n"
    "cell:\n  robots: [{id: r0, model: ur5}]\n  tracker: {outlier_rate: 0.0}\n"
    "poses: {program: grid, count: 64, per_iteration: 8}\nvalidation: {count: 30}\n"
    "effects:\n" + "".join(f"  {e}: {{enabled: false}}\n" for e in OFF)
)


def test_tracker_covariance_is_radial_and_transverse():
    spec = TrackerSpec(position=(0.0, 0.0, 0.0))
    near, far = point_covariances(np.array([[2.5, 0, 0], [4.5, 0, 0]]), spec, 0.0)
    np.testing.assert_allclose(np.diag(near), np.array([5.0, 10.0, 10.0]) ** 2 * 1e-12)
    np.testing.assert_allclose(np.diag(far), np.array([17.0, 22.0, 22.0]) ** 2 * 1e-12)
    scattered = point_covariances(np.array([[2.5, 0, 0]]), spec, 3e-6)[0]
    np.testing.assert_allclose(np.diag(scattered), (np.array([25.0, 100, 100]) + 9) * 1e-12)


def test_bound_shrinks_as_one_over_sqrt_n(scenario_text):
    sim = CellSimulation(scenario_from_text(GEOMETRY_ONLY), 0)
    pb = problem_for(sim, 0)
    q = sim.programs[0].poses
    one = information_limit(sim.arms[0], pb.identifiable, q, sim.validation_q[0], sim.tracker.spec)
    four = information_limit(
        sim.arms[0], pb.identifiable, np.tile(q, (4, 1)), sim.validation_q[0], sim.tracker.spec
    )
    np.testing.assert_allclose(four.predicted_e_rms_m, one.predicted_e_rms_m / 2, rtol=1e-6)
    assert 1e-6 < one.predicted_e_rms_m < 20e-6  # microns: tracker noise over 64 poses


def test_lm_on_a_geometry_only_twin_sits_near_the_bound():
    loaded = scenario_from_text(GEOMETRY_ONLY)
    finals, bounds = [], []
    for ep in range(4):
        # A perfectly repeatable twin: the weighting assumes no scatter (the datasheet's would).
        lm = CalibratorEntry(name="lm", kind="lm", options={"scatter_um": 0.0})
        r = run_episode(loaded, lm, ep)
        finals.append(r.trace_mm[0, -1])
        bounds.append(r.crb_mm[0])
    ratio = np.sqrt(np.mean(np.square(finals))) / np.sqrt(np.mean(np.square(bounds)))
    assert 0.8 < ratio < 1.25, (ratio, finals, bounds)


def test_extrapolation_poses_lie_outside_the_region_inside_the_scaled_box():
    sim = CellSimulation(scenario_from_text(GEOMETRY_ONLY), 0)
    geom, region = sim.arms[0], sim.regions[0]
    from fleetcal.cells.kinematics import tool_positions

    p = tool_positions(geom, np.zeros(39), sim.extrapolation_q[0])[0]
    local = (p - geom.base_position - geom.base_rotation @ np.asarray(region.center_m)) @ (
        geom.base_rotation
    )
    half = np.asarray(region.size_m) / 2
    assert len(p) == 30
    assert np.all(np.any(np.abs(local) > half, axis=1))
    assert np.all(np.abs(local) <= 1.5 * half + 1e-12)
    crb, crb_ext = information_limits(sim, [problem_for(sim, 0).identifiable], 40)
    assert crb_ext[0] > crb[0]  # the data constrain the model less outside where they lie
