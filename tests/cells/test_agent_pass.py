"""The agents' half of a cell step as one compiled call (agent_pass) gives bitwise what
apply_actions, observations and step_scores give one after another, on real cell states, for
every reward kind, with delayed readings and on the last step."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.agent_pass import agent_step
from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import P_MAX, RewardConfig
from fleetcal.cells.cell_batch_mdp import (
    apply_actions,
    observations,
    padded_readings,
    step_scores,
)
from fleetcal.cells.cell_layouts import grid_cell

DELAY = "disturbances:\n  - {type: comm_delay, start: 2, duration: 3, delay_iterations: 1}\n"


def _separate(cell: CalibrationCell, actions: np.ndarray, cfg: RewardConfig, k: int, h: int):
    """The step's agent half as CalibrationCell.step made it before agent_pass."""
    out = cell.outcome
    x, excess = apply_actions(cell.x, actions, cell.stacked)
    obs, rms, ewma, pred = observations(
        cell.stack, cell.stacked, x, out.batches, cell.ewma_mm, cell.columns,
        cell.validation_q, padded_readings(out),
    )  # fmt: skip
    e_new, e_next, r = step_scores(
        cfg, pred, out.validation_truth, out.validation_truth * 1.0001, cell.e_prev_mm,
        cell.e_initial_mm, actions, cell.stacked.mask, excess, out.skipped_collision,
        max(cell.sim.n_meas, 1), k, h,
    )  # fmt: skip
    return x, excess, obs, ewma, rms, e_new, e_next, r


@pytest.mark.parametrize("kind", ["multi_objective", "sparse", "time_weighted"])
@pytest.mark.parametrize("extra", ["", DELAY], ids=["fresh", "delayed"])
def test_agent_pass_is_the_separate_calls(kind: str, extra: str) -> None:
    cell = CalibrationCell(grid_cell(3, iterations=8, extra=extra))
    cell.reset()
    cfg = RewardConfig(**{**cell.reward_config.__dict__, "kind": kind})
    rng = np.random.default_rng(3)
    h = cell.horizon
    for k in range(h):
        actions = rng.uniform(-1.5, 1.5, (3, P_MAX))  # beyond the trust region too
        out = cell.outcome
        got = agent_step(
            cell.stack, cell.stacked, cell.x, actions, padded_readings(out), cell.validation_q,
            cell.ewma_mm, cell.columns, cfg, out.validation_truth, out.validation_truth * 1.0001,
            cell.e_prev_mm, cell.e_initial_mm, out.skipped_collision, max(cell.sim.n_meas, 1),
            k, h,
        )  # fmt: skip
        want = _separate(cell, actions, cfg, k, h)
        assert [v.tobytes() for v in got] == [v.tobytes() for v in want]
        assert np.isfinite(got[7]).all()
        cell.step(actions * 0.1)
