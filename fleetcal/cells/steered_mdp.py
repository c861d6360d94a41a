"""The calibration MDP of the learned calibrator: a policy that steers each arm's EKF.

Pure numpy over a leading row axis (one row per arm); the training env, the rsl-rl adapter and
the deployed `rl` calibrator all build observations with `FeatureState.observe`, so a policy
sees the same features wherever it runs.

Action (ACTION_DIM = 4 per arm, each clipped to [-1, 1]; zero = the default EKF):
  0  process noise x 10^(Q_LOG10 a)        forgetting: track faster or average longer
  1  chi-square gate x 10^(GATE_UP_LOG10 a) for a > 0, x 10^(GATE_LOG10 a) for a < 0:
     open the gate up to 1000x (a fault or wear moves every point of a batch at once, and
     the default gate then rejects the very evidence of it), or tighten it 10x (bursts)
  2  Kalman gain x 2^(GAIN_LOG2 a)         take more or less of the correction
  3  forget now: covariance moved max(a, 0)^2 of the way back to its prior; for a filter
     with a fading memory of its own (mhe_fading), a < 0 withholds -a of that fading instead
A policy that steers mhe_elastic (WINDOW_ACTION_DIM = 5) has a fifth:
  4  re-solve window x 2^(WINDOW_LOG2 min(a, 0)): the whole window (40 batches) at a >= 0,
     down to the last batch alone at a = -1 (cells/moving_window.py), so that after a fault
     the re-solve can drop what no longer holds. Policies of the plain filters have four.

Observation of one arm (OBS_DIM = 3 * P_MAX + N_OWN + N_NEIGHBOUR), slot k = parameter k:
  [0, P)        last update's step of each slot / trust region, clipped +-5
  [P, 2P)       log10(posterior / prior std) of each slot / 2
  [2P, 3P)      mask: 1 where the slot is identifiable for this arm and pose program
  3P + 0..21    own globals (OWN_NAMES): innovation statistics of this iteration's batch at
                the prior (mean NIS / 3 dof, max NIS / gate, fraction over the gate), residual
                vs its EWMA, NIS EWMA, iterations since the last jump, accepted fraction of the
                last update, points delivered, covariance log-det and trace summaries,
                auxiliary readings (temperature change, declared payload), iteration, lost
                fraction, clearance, iteration period, previous action
  3P + 22..25   neighbours (NEIGHBOUR_NAMES): whether the arm has cell neighbours, mean and
                max of their NIS feature, fraction of them in a jump this iteration. Zero for
                a single arm, or when the feature is switched off (ablation).
A "jump" is a batch with at least half of its points over the default gate.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells.calibration_mdp import RESIDUAL_FLOOR_MM, IterationContext, RewardConfig
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.steered_ekf import Innovations, SteeredEKF, Steering

P_MAX = N_PARAMS
ACTION_DIM = 4
WINDOW_ACTION_DIM = ACTION_DIM + 1
#: The action columns by name (the window column only for the filters with a window).
ACTION_NAMES = ("q", "gate", "gain", "forget", "window")
WINDOW_LOG2 = np.log2(40.0)  # a = -1 keeps 1 batch of mhe_elastic's 40
Q_LOG10, GATE_LOG10, GATE_UP_LOG10, GAIN_LOG2 = 2.0, 1.0, 3.0, 1.0
OWN_NAMES = (
    "nis_mean",
    "nis_max_over_gate",
    "over_gate_fraction",
    "log_residual_mm",
    "residual_vs_ewma",
    "nis_ewma",
    "since_jump",
    "accepted_fraction",
    "points_delivered",
    "no_points",
    "logdet_per_slot",
    "log_trace_ratio",
    "temperature_change",
    "payload_fraction",
    "iteration",
    "lost_fraction",
    "clearance",
    "log_period",
    "prev_q",
    "prev_gate",
    "prev_gain",
    "prev_forget",
)
NEIGHBOUR_NAMES = ("has_neighbours", "neighbour_nis_mean", "neighbour_nis_max", "shared_jump")
N_OWN, N_NEIGHBOUR = len(OWN_NAMES), len(NEIGHBOUR_NAMES)
OBS_DIM = 3 * P_MAX + N_OWN + N_NEIGHBOUR
STEP_CLIP = 5.0
JUMP_FRACTION = 0.5
SINCE_JUMP_CAP = 20.0
POINTS_SCALE = 8.0
ITERATION_SCALE = 100.0


def as_rows(actions: np.ndarray) -> np.ndarray:
    """Actions as (R, ACTION_DIM or WINDOW_ACTION_DIM), clipped to [-1, 1]."""
    a = np.asarray(actions, float)
    dim = a.shape[-1] if a.ndim and a.shape[-1] == WINDOW_ACTION_DIM else ACTION_DIM
    return np.clip(a.reshape(-1, dim), -1.0, 1.0)


def steering(actions: np.ndarray) -> Steering:
    """Map actions (R, 4 or 5) to the filter's steering; zero action -> neutral exactly."""
    a = as_rows(actions)
    window = None
    if a.shape[1] == WINDOW_ACTION_DIM:
        window = 2.0 ** (WINDOW_LOG2 * np.minimum(a[:, 4], 0.0))
    return Steering(
        q_scale=10.0 ** (Q_LOG10 * a[:, 0]),
        gate_scale=10.0 ** (np.where(a[:, 1] > 0, GATE_UP_LOG10, GATE_LOG10) * a[:, 1]),
        gain=2.0 ** (GAIN_LOG2 * a[:, 2]),
        forget=np.maximum(a[:, 3], 0.0) ** 2,
        window_scale=window,
        forget_down=np.maximum(-a[:, 3], 0.0),
    )


def context_arrays(contexts: Sequence[IterationContext]) -> np.ndarray:
    """(R, 6): temperature change / 10 K, payload fraction, iteration / 100 (capped at 1),
    lost fraction, clearance / 2 m (capped at 1), log10(period / 60 s)."""
    return np.array(
        [
            (
                c.temperature_change_K / 10.0,
                c.payload_fraction,
                min(c.iteration / ITERATION_SCALE, 1.0),
                c.lost_fraction,
                min(c.clearance_m, 2.0) / 2.0,
                np.log10(max(c.period_s, 1e-3) / 60.0),
            )
            for c in contexts
        ]
    ).reshape(-1, 6)


def _log10(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.clip(np.log10(np.maximum(v, 10.0**lo)), lo, hi)


def neighbour_block(nis_feature: np.ndarray, jump: np.ndarray) -> np.ndarray:
    """NEIGHBOUR_NAMES for each arm of one cell (n, 4), from every arm's NIS feature and jump
    flag: what the others report (over the cell's telemetry in a real cell)."""
    n = len(nis_feature)
    out = np.zeros((n, N_NEIGHBOUR))
    if n < 2:
        return out
    for r in range(n):
        others = np.arange(n) != r
        f = nis_feature[others]
        out[r] = (1.0, f.mean(), f.max(), jump[others].mean())
    return out


class FeatureState:
    """Per-row memory the observation needs beyond the filter: residual and NIS EWMAs,
    iterations since the last jump, last step, last accepted fraction, previous action."""

    def __init__(self, rows: int) -> None:
        self.ewma_mm = np.full(rows, np.nan)
        self.nis_ewma = np.full(rows, np.nan)
        self.since_jump = np.full(rows, SINCE_JUMP_CAP)
        self.step = np.zeros((rows, P_MAX))
        self.accepted = np.ones(rows)
        self.prev_action = np.zeros((rows, ACTION_DIM))
        self.jump = np.zeros(rows, bool)
        self.nis_feature = np.zeros(rows)

    def reset_rows(self, rows: slice | np.ndarray) -> None:
        self.ewma_mm[rows], self.nis_ewma[rows] = np.nan, np.nan
        self.since_jump[rows] = SINCE_JUMP_CAP
        self.step[rows], self.accepted[rows], self.prev_action[rows] = 0.0, 1.0, 0.0
        self.jump[rows], self.nis_feature[rows] = False, 0.0

    def after_update(
        self, x_before: np.ndarray, ekf: SteeredEKF, accepted: np.ndarray, actions: np.ndarray
    ) -> None:
        """Remember what the last (steered) update did (geometric slots; an elastic filter's
        compliance and backlash states are not observed slot by slot)."""
        g = slice(0, P_MAX)
        self.step = np.where(ekf.mask[:, g], (ekf.x[:, g] - x_before[:, g]) / ekf.trust[:, g], 0.0)
        self.accepted = np.where(np.isfinite(accepted), accepted, self.accepted)
        self.prev_action = as_rows(actions)[:, :ACTION_DIM]  # the window's is not observed

    def observe(
        self,
        inn: Innovations,
        ekf: SteeredEKF,
        ctx: np.ndarray,
        groups: Sequence[np.ndarray] | None,
    ) -> np.ndarray:
        """Observation (R, OBS_DIM) float32 of the current batch; updates the EWMAs and the
        jump counter. groups: row indices of each cell (None: no neighbour features)."""
        R = inn.w.shape[0]
        n = inn.n_points
        measured = n > 0
        gate = ekf.tuning.gate
        with np.errstate(invalid="ignore", divide="ignore"):
            nis_mean = np.where(measured, inn.d2.sum(axis=1) / np.maximum(n, 1) / 3.0, np.nan)
            over = np.where(measured, ((inn.d2 >= gate) & (inn.w > 0)).sum(axis=1) / n, 0.0)
        nis_max = np.where(measured, inn.d2.max(axis=1) / gate, np.nan)
        resid = inn.residual_mm()
        prev_ewma = self.ewma_mm
        self.ewma_mm = np.where(
            measured,
            np.where(np.isfinite(prev_ewma), 0.2 * resid + 0.8 * prev_ewma, resid),
            prev_ewma,
        )
        self.nis_ewma = np.where(
            measured,
            np.where(np.isfinite(self.nis_ewma), 0.2 * nis_mean + 0.8 * self.nis_ewma, nis_mean),
            self.nis_ewma,
        )
        self.jump = measured & (over >= JUMP_FRACTION)
        self.since_jump = np.where(self.jump, 0.0, np.minimum(self.since_jump + 1, SINCE_JUMP_CAP))
        ref = np.where(np.isfinite(prev_ewma), prev_ewma, resid)
        resid_feat = np.where(measured, resid, np.where(np.isfinite(prev_ewma), prev_ewma, 1.0))
        std = ekf.std_ratio()[:, :P_MAX]
        m = ekf.mask[:, :P_MAX]
        log_std = np.where(m, _log10(std, -4.0, 1.0), 0.0)
        k = np.maximum(m.sum(axis=1), 1)
        var = np.diagonal(ekf.P, axis1=1, axis2=2)[:, :P_MAX].sum(axis=1)
        var0 = np.diagonal(ekf.P0, axis1=1, axis2=2)[:, :P_MAX].sum(axis=1)
        self.nis_feature = np.where(measured, _log10(nis_mean, -2.0, 4.0) / 2.0, 0.0)
        own = np.zeros((R, N_OWN))
        own[:, 0] = self.nis_feature
        own[:, 1] = np.where(measured, _log10(nis_max, -3.0, 4.0) / 2.0, 0.0)
        own[:, 2] = over
        own[:, 3] = _log10(resid_feat, np.log10(RESIDUAL_FLOOR_MM), 2.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(measured & np.isfinite(ref), resid / np.maximum(ref, 1e-9), 1.0)
        own[:, 4] = np.clip(np.log10(np.maximum(ratio, 1e-3)), -2.0, 2.0)
        own[:, 5] = np.where(
            np.isfinite(self.nis_ewma), _log10(self.nis_ewma, -2.0, 4.0) / 2.0, 0.0
        )
        own[:, 6] = self.since_jump / SINCE_JUMP_CAP
        own[:, 7] = self.accepted
        own[:, 8] = n / POINTS_SCALE
        own[:, 9] = ~measured
        own[:, 10] = log_std.sum(axis=1) / k / 2.0
        own[:, 11] = _log10(var / np.maximum(var0, 1e-300), -8.0, 2.0) / 2.0
        own[:, 12:18] = ctx
        own[:, 18:22] = self.prev_action
        neigh = np.zeros((R, N_NEIGHBOUR))
        for g in groups or ():
            g = np.asarray(g)
            neigh[g] = neighbour_block(self.nis_feature[g], self.jump[g])
        slots = np.concatenate(
            [np.clip(self.step, -STEP_CLIP, STEP_CLIP), log_std / 2.0, m.astype(float)], axis=1
        )
        return np.concatenate([slots, own, neigh], axis=1).astype(np.float32)


def rewards(
    cfg: RewardConfig,
    e_prev_mm: np.ndarray,
    e_new_mm: np.ndarray,
    e_initial_mm: np.ndarray,
    actions: np.ndarray,
    iteration: np.ndarray,
    horizon: np.ndarray,
    baseline_mm: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """multi_objective: log-improvement of the true validation error over this update (the
    truth's own drift is not the agent's) minus action_cost * mean(a^2); sparse:
    log(E_0 / E_K) at the last update only; time_weighted: -(E_k+1 / E_0) / K every update.
    With an excursion_cost c, every kind also pays c * (E_k+1 - E_k)+ / E_0: what an update made
    worse at the same truth (a burst let in), which E_T alone weighs as one iteration of 40.
    baseline_mm (E_k, E_k+1 of the unsteered filter on the same batches): with
    cfg.paired_baseline the baseline's own reward is subtracted, so the return is what the
    steering gained over the filter it steers (the optimum is the same; the variance from the
    regime drawn cancels)."""
    a = as_rows(actions)
    cost = cfg.action_cost * (a**2).mean(axis=1)
    gain = _gain(cfg, e_prev_mm, e_new_mm, e_initial_mm, iteration, horizon)
    if cfg.paired_baseline and baseline_mm is not None:
        gain = gain - _gain(cfg, *baseline_mm, e_initial_mm, iteration, horizon)
    return gain - cost


def _gain(
    cfg: RewardConfig,
    e_prev_mm: np.ndarray,
    e_new_mm: np.ndarray,
    e_initial_mm: np.ndarray,
    iteration: np.ndarray,
    horizon: np.ndarray,
) -> np.ndarray:
    floor = RESIDUAL_FLOOR_MM
    e_prev, e_new = np.maximum(e_prev_mm, floor), np.maximum(e_new_mm, floor)
    if cfg.kind == "sparse":
        last = np.asarray(iteration) >= np.asarray(horizon) - 1
        gain = np.where(last, np.log(np.maximum(e_initial_mm, floor) / e_new), 0.0)
    elif cfg.kind == "time_weighted":
        gain = -(e_new / np.maximum(e_initial_mm, floor)) / np.asarray(horizon, float)
    else:
        gain = np.log(e_prev / e_new)
    if cfg.excursion_cost:
        worse = np.maximum(e_new - e_prev, 0.0) / np.maximum(e_initial_mm, floor)
        gain = gain - cfg.excursion_cost * worse
    return gain


@dataclass(frozen=True)
class CriticLayout:
    """Privileged features appended to the policy observation for the critic."""

    own: int = P_MAX + 4  # true slot error / prior, log10 true E_rms, fault, burst, dropout
    cell: int = 5  # arms / 4, mean and max log10 E_rms, any fault, mean burst

    @property
    def dim(self) -> int:
        return self.own + self.cell
