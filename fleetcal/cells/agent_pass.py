"""The agents' half of a cell step in one compiled call: the actions into the estimates, the
Gauss-Newton pass, the observation rows and the step's scores.

Why: CalibrationCell.step made these four kernel calls (mdp_kernels.apply_actions,
kin_kernels.gauss_newton, mdp_kernels.observation_rows_of_columns, mdp_kernels.step_scores)
with their argument preparation around each, a tenth of a small cell's step. This kernel
calls the same four in the same order on the same arrays, so every value is bitwise theirs
(tests/cells/test_agent_pass.py); the reward's log stays numpy's (step_scores says why).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fleetcal.cells import (
    arm_stack,
    calibration_mdp,
    cell_batch_mdp,
    iteration_context,
    kin_kernels,
    mdp_kernels,
)
from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import (
    DEV_CLIP,
    P_MAX,
    RESIDUAL_FLOOR_MM,
    STEP_CLIP,
    RewardConfig,
)
from fleetcal.cells.cell_batch_mdp import SCORE_KINDS, StackedModels
from fleetcal.cells.iteration_context import ContextColumns
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.kin_kernels import gauss_newton
from fleetcal.cells.mdp_kernels import apply_actions, observation_rows_of_columns, step_scores

JIT = {"cache": True, "nogil": True, "fastmath": False}


@nb.njit(**JIT)
def agent_pass(tab, models, x, actions, readings, val_q, ewma, columns, truth, next_truth,
               e_prev, e_initial, skipped, n_meas, scoring):  # fmt: skip
    """New estimates (A, 39), trust excess (A,), observations, new EWMA, residual RMS (A,),
    E_rms against truth and next_truth (A,), the gain's argument and the cost (A,)."""
    sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot = tab
    mask, trust, prior_sigma, diag = models
    q, points, weight = readings
    lost, temperature, payload, clearance, time_fraction = columns
    kind, action_cost, trust_penalty, collision_penalty, last, horizon = scoring
    x_new, excess = apply_actions(x, actions, mask, trust)
    step, sq, n, predicted = gauss_newton(sign, offset, a_nom, d_nom, alpha_nom, tool_nom,
                                          base_pos, base_rot, x_new, q, points, weight, mask,
                                          diag, val_q)  # fmt: skip
    obs, new_ewma, rms = observation_rows_of_columns(
        step, sq, n, x_new, mask, trust, prior_sigma, ewma, lost, temperature, payload,
        clearance, time_fraction, STEP_CLIP, DEV_CLIP, RESIDUAL_FLOOR_MM,
    )  # fmt: skip
    e_new, e_next, gain, cost = step_scores(
        predicted, truth, next_truth, e_prev, e_initial, actions, mask, excess, skipped, n_meas,
        kind, action_cost, trust_penalty, collision_penalty, last, horizon, RESIDUAL_FLOOR_MM,
    )  # fmt: skip
    return x_new, excess, obs, new_ewma, rms, e_new, e_next, gain, cost


def agent_step(
    stack: ArmStack,
    models: StackedModels,
    x: np.ndarray,
    actions: np.ndarray,
    readings: tuple[np.ndarray, np.ndarray, np.ndarray],
    validation_q: np.ndarray,
    ewma_mm: np.ndarray,
    contexts: ContextColumns,
    cfg: RewardConfig,
    truth: np.ndarray,
    next_truth: np.ndarray,
    e_prev_mm: np.ndarray,
    e_initial_mm: np.ndarray,
    skipped: np.ndarray,
    n_meas: int,
    iteration: int,
    horizon: int,
) -> tuple[np.ndarray, ...]:
    """cell_batch_mdp.apply_actions, then observations at the new estimates (of the padded
    readings, with the context columns), then step_scores, as one call: x (A, 39), excess,
    obs, EWMA, residual RMS, e_new, e_next, rewards (A,)."""
    c = contexts
    kind = SCORE_KINDS[cfg.kind]
    last = iteration == horizon - 1
    x_new, excess, obs, ewma, rms, e_new, e_next, gain, cost = agent_pass(
        stack._tab,
        (models.mask, models.trust, models.prior_sigma, models.gn_diag),
        x,
        np.ascontiguousarray(np.asarray(actions, float)[:, :P_MAX]),
        tuple(np.ascontiguousarray(v, dtype=float) for v in readings),
        validation_q,
        np.asarray(ewma_mm, float),
        (c.lost_fraction, c.temperature_change_K, c.payload_fraction, c.clearance_m,
         c.iteration / max(c.horizon, 1)),
        truth,
        next_truth,
        e_prev_mm,
        e_initial_mm,
        skipped,
        n_meas,
        (kind, cfg.action_cost, cfg.trust_penalty, cfg.collision_penalty, last, horizon),
    )  # fmt: skip
    if kind == 0 or (kind == 1 and last):
        gain = np.log(gain)
    return x_new, excess, obs, ewma, rms, e_new, e_next, gain - cost


# Kernels here use kernels or constants of these modules: an edit there recompiles them
# (kernel_cache).
depends_on(
    globals(),
    arm_stack,
    calibration_mdp,
    cell_batch_mdp,
    iteration_context,
    kin_kernels,
    mdp_kernels,
)
