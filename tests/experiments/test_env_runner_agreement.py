"""The env and `fleetcal run` agree: LM driving the agents through the cell (action =
(x_lm - x) / trust) gives the same E_rms trace as run_episode, for the same seed, with the
shared workspace, collisions and occlusions on."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.collision_world import workspace_for
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.problem import problem_for
from fleetcal.policies.registry import make_calibrator

DISTURBED = """
disturbances:
  - {type: thermal_ramp, start: 1, delta_K: 4.0}
  - {type: payload_change, start: 2, payload_kg: 3.0, robots: [r0]}
  - {type: comm_delay, start: 3, duration: 1, delay_iterations: 1}
"""


def lm_through_cell(loaded, episode: int, entry: CalibratorEntry) -> tuple[np.ndarray, dict]:
    cell = CalibrationCell(loaded, episode)
    cell.reset()
    problems = [problem_for(cell.sim, a) for a in range(cell.n_agents)]
    cals = [make_calibrator(entry.kind, dict(entry.options), entry.name) for _ in problems]
    for cal, pb in zip(cals, problems, strict=True):
        cal.reset(pb)
    counts = {"skipped_collision": 0, "lost_occlusion": 0}
    while not cell.done:
        actions = np.zeros((cell.n_agents, P_MAX))
        for a, (cal, model) in enumerate(zip(cals, cell.models, strict=True)):
            x_new = cal.update(cell.outcome.batches[a], cell.contexts[a])
            actions[a] = np.where(model.mask, (x_new - cell.x[a]) / model.trust, 0.0)
        _, _, _, _, infos = cell.step(actions)
        for key in counts:
            counts[key] += sum(i[key] for i in infos)
    return cell.trace_mm, counts


def test_cell_agent_models_match_the_calibrators_problems() -> None:
    loaded = grid_cell(2, spacing_m=1.0, iterations=1, validation=3)
    cell = CalibrationCell(loaded)
    cell.reset()
    for a, model in enumerate(cell.models):
        ref = problem_for(cell.sim, a).agent_model()
        np.testing.assert_array_equal(model.identifiable, ref.identifiable)
        np.testing.assert_array_equal(model.trust, ref.trust)
        np.testing.assert_array_equal(model.prior_sigma, ref.prior_sigma)
        assert model.meas_sigma_m == ref.meas_sigma_m


@pytest.mark.parametrize(
    ("n_robots", "extra"), [(1, ""), (2, DISTURBED)], ids=["one_arm", "shared_cell"]
)
def test_lm_trace_env_equals_runner(n_robots: int, extra: str) -> None:
    # Arms 0.6 m apart with the tracker low behind r1: some poses collide, some are hidden.
    loaded = grid_cell(
        n_robots,
        spacing_m=0.6,
        iterations=5,
        validation=6,
        pose_count=8,
        tracker_m=(2.0, 0.0, 0.4),
        extra=extra,
    )
    entry = CalibratorEntry(name="lm", kind="lm")
    trace, counts = lm_through_cell(loaded, 1, entry)
    result = run_episode(loaded, entry, 1, workspace=workspace_for(loaded))
    np.testing.assert_allclose(trace, result.trace_mm, rtol=0, atol=1e-9)
    if n_robots > 1:
        # The shared workspace really acted in this cell, in both paths alike.
        assert counts["skipped_collision"] == int(result.skipped_collision.sum()) > 0
        assert counts["lost_occlusion"] == int(result.lost_occlusion.sum()) > 0
