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
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.params import N_PARAMS


@dataclass(frozen=True)
class StackedModels:
    """AgentModel fields stacked over agents: mask, trust, prior (A, 39), meas_sigma (A,)."""

    mask: np.ndarray
    trust: np.ndarray
    prior_sigma: np.ndarray
    meas_sigma_m: np.ndarray

    @staticmethod
    def of(models: Sequence[AgentModel]) -> StackedModels:
        return StackedModels(
            np.stack([m.mask for m in models]),
            np.stack([m.trust for m in models]),
            np.stack([m.prior_sigma for m in models]),
            np.array([m.meas_sigma_m for m in models]),
        )


def pad_batches(batches: Sequence[Sequence[MeasurementBatch]]) -> tuple[np.ndarray, ...]:
    """Every agent's delivered batches concatenated and zero-padded to a common length:
    q (A, M, 6), points (A, M, 3), weight (A, M) in {0, 1}; M >= 1."""
    qs = [[b.q for b in bs if len(b)] for bs in batches]
    counts = [sum(len(x) for x in q) for q in qs]
    A, M = len(batches), max(max(counts, default=0), 1)
    q = np.zeros((A, M, 6))
    p = np.zeros((A, M, 3))
    w = np.zeros((A, M))
    for a, bs in enumerate(batches):
        n = counts[a]
        if n:
            q[a, :n] = np.concatenate([b.q for b in bs if len(b)])
            p[a, :n] = np.concatenate([b.points for b in bs if len(b)])
            w[a, :n] = 1.0
    return q, p, w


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

    Non-identifiable columns are zeroed and given a unit diagonal, which decouples them, so
    the identifiable block solves exactly calibration_mdp.gauss_newton_step's system."""
    A = x.shape[0]
    V = 0 if validation_q is None else validation_q.shape[1]
    q_all = q if validation_q is None else np.concatenate([validation_q, q], axis=1)
    J, pred_all = stack.jacobian(x, q_all, skip=V)
    pred = pred_all[:, V:]
    res = (points - pred) * weight[..., None]  # (A, M, 3)
    Jm = (J * weight[..., None, None]).reshape(A, -1, N_PARAMS) * models.mask[:, None, :]
    w_prior = models.meas_sigma_m[:, None] / models.prior_sigma
    diag = np.where(models.mask, GN_DAMPING * w_prior**2, 1.0)
    JT = np.swapaxes(Jm, 1, 2)
    H = JT @ Jm
    H[:, np.arange(N_PARAMS), np.arange(N_PARAMS)] += diag
    g = JT @ res.reshape(A, -1, 1)
    n = weight.sum(axis=1)
    has = n > 0
    step = np.where(has[:, None], np.linalg.solve(H, g)[..., 0], 0.0)
    sq = np.sum(res * res, axis=(1, 2))
    rms = np.where(has, np.sqrt(sq / np.maximum(n, 1)) * 1e3, np.nan)
    return step, rms, (pred_all[:, :V] if validation_q is not None else None)


def observations(
    stack: ArmStack,
    models: StackedModels,
    x: np.ndarray,
    batches: Sequence[Sequence[MeasurementBatch]],
    ewma_mm: np.ndarray,
    contexts: Sequence[IterationContext],
    validation_q: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """calibration_mdp.agent_observation for every agent: obs (A, OBS_DIM) float32, residual
    RMS (A,), the updated EWMA (A,), and validation predictions (see residual_features)."""
    q, p, w = pad_batches(batches)
    step, rms, val_pred = residual_features(stack, models, x, q, p, w, validation_q)
    measured = np.isfinite(rms)
    prev_ok = np.isfinite(ewma_mm)
    rms_feat = np.where(measured, rms, np.where(prev_ok, ewma_mm, 1.0))
    new_ewma = np.where(measured, np.where(prev_ok, 0.2 * rms + 0.8 * ewma_mm, rms), ewma_mm)
    ewma_feat = np.where(np.isfinite(new_ewma), new_ewma, 1.0)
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
    mask = models.mask
    globals_ = np.column_stack(
        [
            np.log10(np.maximum(rms_feat, RESIDUAL_FLOOR_MM)),
            np.log10(np.maximum(ewma_feat, RESIDUAL_FLOOR_MM)),
            ctx,
        ]
    )
    step_obs = np.clip(np.where(mask, step / models.trust, 0.0), -STEP_CLIP, STEP_CLIP)
    dev = np.clip(np.where(mask, x / models.prior_sigma, 0.0), -DEV_CLIP, DEV_CLIP)
    obs = np.concatenate([step_obs, dev, mask.astype(float), globals_], axis=1)
    return obs.astype(np.float32), rms, new_ewma, val_pred


def apply_actions(
    x: np.ndarray, actions: np.ndarray, models: StackedModels
) -> tuple[np.ndarray, np.ndarray]:
    """calibration_mdp.apply_action per row: new estimates (A, 39), trust excess (A,)."""
    a = np.asarray(actions, float)[:, :P_MAX]
    mask = models.mask
    excess = np.sum(np.where(mask, np.maximum(np.abs(a) - 1.0, 0.0), 0.0), axis=1) / np.maximum(
        mask.sum(axis=1), 1
    )
    return x + np.where(mask, models.trust * np.clip(a, -1.0, 1.0), 0.0), excess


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
        cfg.action_cost * np.mean(np.where(mask, a, 0.0) ** 2, axis=1)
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
    return np.sqrt(np.mean(np.sum(d * d, axis=-1), axis=1)) * 1e3
