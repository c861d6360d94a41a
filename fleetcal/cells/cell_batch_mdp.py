"""calibration_mdp for every agent of a cell at once: observation, action and reward as array
operations over the agent axis.

calibration_mdp defines the MDP one agent at a time (that is what a deployed policy calls);
here the same formulas run stacked, so a cell step costs one Jacobian evaluation and one
batched solve whatever the arm count. tests/cells/test_calibration_cell.py checks every
function against its one-agent original.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells import mdp_kernels
from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.calibration_mdp import (
    DEV_CLIP,
    GN_DAMPING,
    P_MAX,
    RESIDUAL_FLOOR_MM,
    STEP_CLIP,
    AgentModel,
    IterationContext,
    RewardConfig,
)
from fleetcal.cells.cell_sim import IterationOutcome, MeasurementBatch
from fleetcal.cells.iteration_context import ContextColumns


@dataclass(frozen=True)
class StackedModels:
    """AgentModel fields stacked over agents: mask, trust, prior (A, 39), meas_sigma (A,);
    gn_diag (A, 39) is the Gauss-Newton prior damping they imply (fixed per episode)."""

    mask: np.ndarray
    trust: np.ndarray
    prior_sigma: np.ndarray
    meas_sigma_m: np.ndarray
    gn_diag: np.ndarray

    @staticmethod
    def of(models: Sequence[AgentModel]) -> StackedModels:
        mask = np.stack([m.mask for m in models])
        prior = np.stack([m.prior_sigma for m in models])
        meas = np.array([m.meas_sigma_m for m in models])
        w_prior = meas[:, None] / prior
        diag = np.where(mask, GN_DAMPING * w_prior**2, 1.0)
        return StackedModels(mask, np.stack([m.trust for m in models]), prior, meas, diag)


def pad_batches(batches: Sequence[Sequence[MeasurementBatch]]) -> tuple[np.ndarray, ...]:
    """Every agent's delivered batches concatenated and zero-padded to a common length:
    q (A, M, 6), points (A, M, 3), weight (A, M) in {0, 1}; M >= 1."""
    A = len(batches)
    counts = [sum(len(b.q) for b in bs) for bs in batches]
    M = max(max(counts, default=0), 1)
    q = np.zeros((A, M, 6))
    p = np.zeros((A, M, 3))
    w = np.zeros((A, M))
    for a, bs in enumerate(batches):
        start = 0
        for b in bs:
            end = start + len(b.q)
            q[a, start:end] = b.q
            p[a, start:end] = b.points
            start = end
        w[a, :start] = 1.0
    return q, p, w


def padded_readings(out: IterationOutcome) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """pad_batches(out.batches), taken from the step's own padded readings where it has
    them (IterationOutcome.fresh: the same arrays, without the per-arm round trip)."""
    if out.fresh is not None:
        return out.fresh[0], out.fresh[1], out.fresh[2]
    return pad_batches(out.batches)


def residual_features(
    stack: ArmStack,
    models: StackedModels,
    x: np.ndarray,
    q: np.ndarray,
    points: np.ndarray,
    weight: np.ndarray,
    validation_q: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Damped Gauss-Newton steps (A, 39), residual RMS (A,) in mm (NaN: no points), and the
    predicted tool points at validation_q (A, V, 6) if given (same FK pass).

    The kernel solves the identifiable block only, which is calibration_mdp.gauss_newton_step's
    system (by Cholesky: last-bit differences from its LU solve); other columns step 0."""
    val_q = np.zeros((x.shape[0], 0, 6)) if validation_q is None else validation_q
    step, sq, n, val_pred = stack.gauss_newton(
        x, q, points, weight, models.mask, models.gn_diag, val_q
    )
    # NaN where nothing was measured; a divide under np.errstate costs more than the rest.
    rms = np.full(sq.shape, np.nan)
    np.divide(sq, n, out=rms, where=n > 0)
    rms = np.sqrt(rms) * 1e3
    return step, rms, (val_pred if validation_q is not None else None)


def observations(
    stack: ArmStack,
    models: StackedModels,
    x: np.ndarray,
    batches: Sequence[Sequence[MeasurementBatch]],
    ewma_mm: np.ndarray,
    contexts: Sequence[IterationContext] | ContextColumns,
    validation_q: np.ndarray | None = None,
    padded: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """calibration_mdp.agent_observation for every agent: obs (A, OBS_DIM) float32, residual
    RMS (A,), the updated EWMA (A,), and validation predictions (see residual_features).
    padded: pad_batches(batches) if the caller has it already (padded_readings)."""
    q, p, w = pad_batches(batches) if padded is None else padded
    if isinstance(contexts, ContextColumns):  # one kernel past the Gauss-Newton pass
        val_q = np.zeros((x.shape[0], 0, 6)) if validation_q is None else validation_q
        step, sq, n, val_pred = stack.gauss_newton(x, q, p, w, models.mask, models.gn_diag, val_q)
        c = contexts
        obs, new_ewma, rms = mdp_kernels.observation_rows_of_columns(
            step, sq, n, x, models.mask, models.trust, models.prior_sigma,
            np.asarray(ewma_mm, float), c.lost_fraction, c.temperature_change_K,
            c.payload_fraction, c.clearance_m, c.iteration / max(c.horizon, 1), STEP_CLIP,
            DEV_CLIP, RESIDUAL_FLOOR_MM,
        )  # fmt: skip
        return obs, rms, new_ewma, (val_pred if validation_q is not None else None)
    step, rms, val_pred = residual_features(stack, models, x, q, p, w, validation_q)
    ctx = np.array(
        [
            (
                c.lost_fraction,
                c.temperature_change_K / 10.0,
                c.payload_fraction,
                c.iteration / max(c.horizon, 1),
                min(c.clearance_m, 2.0),
            )
            for c in contexts
        ]
    )
    obs, new_ewma = mdp_kernels.observation_rows(
        step,
        x,
        models.mask,
        models.trust,
        models.prior_sigma,
        rms,
        np.asarray(ewma_mm, float),
        ctx,
        STEP_CLIP,
        DEV_CLIP,
        RESIDUAL_FLOOR_MM,
    )
    return obs, rms, new_ewma, val_pred


def apply_actions(
    x: np.ndarray, actions: np.ndarray, models: StackedModels
) -> tuple[np.ndarray, np.ndarray]:
    """calibration_mdp.apply_action per row: new estimates (A, 39), trust excess (A,)."""
    a = np.ascontiguousarray(np.asarray(actions, float)[:, :P_MAX])
    return mdp_kernels.apply_actions(x, a, models.mask, models.trust)


def rewards(
    cfg: RewardConfig,
    e_prev_mm: np.ndarray,
    e_new_mm: np.ndarray,
    e_initial_mm: np.ndarray,
    actions: np.ndarray,
    mask: np.ndarray,
    excess: np.ndarray,
    collision_fraction: np.ndarray,
    iteration: int,
    horizon: int,
) -> np.ndarray:
    """calibration_mdp.reward per agent (A,)."""
    a = np.asarray(actions, float)[:, :P_MAX]
    cost = (
        cfg.action_cost * ((np.where(mask, a, 0.0) ** 2).sum(axis=1) / a.shape[1])
        + cfg.trust_penalty * excess
        + cfg.collision_penalty * collision_fraction
    )
    floor = RESIDUAL_FLOOR_MM
    if cfg.kind == "sparse":
        last = iteration == horizon - 1
        ratio = np.maximum(e_initial_mm, floor) / np.maximum(e_new_mm, floor)
        gain = np.log(ratio) if last else np.zeros_like(cost)
    elif cfg.kind == "time_weighted":
        gain = -(e_new_mm / np.maximum(e_initial_mm, floor)) / horizon
    else:
        gain = np.log(np.maximum(e_prev_mm, floor) / np.maximum(e_new_mm, floor))
    return gain - cost


def e_rms_mm(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """metrics.e_rms_mm per agent: RMS over the validation poses of (A, V, 3) points, mm."""
    d = truth - predicted
    return np.sqrt((d * d).sum(axis=-1).sum(axis=1) / d.shape[1]) * 1e3


SCORE_KINDS = {"multi_objective": 0, "sparse": 1, "time_weighted": 2}  # mdp_kernels.step_scores


def step_scores(
    cfg: RewardConfig,
    predicted: np.ndarray,
    truth: np.ndarray,
    next_truth: np.ndarray,
    e_prev_mm: np.ndarray,
    e_initial_mm: np.ndarray,
    actions: np.ndarray,
    mask: np.ndarray,
    excess: np.ndarray,
    skipped: np.ndarray,
    n_meas: int,
    iteration: int,
    horizon: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What a cell step scores, in one compiled pass: e_rms_mm(predicted, truth),
    e_rms_mm(predicted, next_truth) and rewards(...) with collision_fraction skipped / n_meas,
    bit for bit those functions' results (tests/cells/test_step_scores.py)."""
    kind = SCORE_KINDS[cfg.kind]
    last = iteration == horizon - 1
    e_new, e_next, gain, cost = mdp_kernels.step_scores(
        predicted, truth, next_truth, e_prev_mm, e_initial_mm,
        np.ascontiguousarray(np.asarray(actions, float)[:, :P_MAX]), mask, excess, skipped, n_meas,
        kind, cfg.action_cost, cfg.trust_penalty, cfg.collision_penalty, last, horizon,
        RESIDUAL_FLOOR_MM,
    )  # fmt: skip
    if kind == 0 or (kind == 1 and last):
        gain = np.log(gain)
    return e_new, e_next, gain - cost
