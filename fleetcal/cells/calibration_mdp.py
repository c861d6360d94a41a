"""The calibration MDP shared by the PettingZoo env, the rsl-rl adapter and the RL calibrator.

Pure numpy, no simulator state: observation layout, action -> parameter step, reward variants.

Observation of one agent (OBS_DIM = 3 * P_MAX + N_GLOBAL):
  [0, P_MAX)            damped Gauss-Newton step of each parameter slot from the latest
                        residuals, divided by the slot's trust region, clipped to +-STEP_CLIP
  [P_MAX, 2 P_MAX)      current deviation from nominal / datasheet prior sigma, clipped +-5
  [2 P_MAX, 3 P_MAX)    mask bit: 1 if the slot is identifiable for this arm and pose program
  then 7 globals:       log10 residual RMS [mm], log10 EWMA of it, fraction of points lost,
                        temperature change / 10 K, payload / rated payload, iteration fraction,
                        clearance to the nearest other arm or obstacle [m] (capped at 2)
Slot k always means parameter k of the 39-vector (fleetcal.cells.params), padded and masked,
so one policy serves every 6-axis arm.

Action: a in [-1, 1]^P_MAX; dx = trust_region * clip(a) on identifiable slots only. The part of
|a| beyond 1 is clipped and penalised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry, chain, chain_jacobian
from fleetcal.cells.params import N_PARAMS

P_MAX = N_PARAMS
N_GLOBAL = 7
OBS_DIM = 3 * P_MAX + N_GLOBAL
STEP_CLIP = 5.0
DEV_CLIP = 5.0
GN_DAMPING = 1.0
RESIDUAL_FLOOR_MM = 1e-3


def gauss_newton_step(
    r: np.ndarray, J: np.ndarray, w_prior: np.ndarray, damping: float = GN_DAMPING
) -> np.ndarray:
    """(J^T J + damping * diag(w^2))^-1 J^T r on the identifiable subset."""
    H = J.T @ J + damping * np.diag(w_prior**2)
    return np.linalg.solve(H, J.T @ r)


@dataclass(frozen=True)
class GlobalFeatures:
    residual_mm: float
    residual_ewma_mm: float
    lost_fraction: float
    temperature_change_K: float
    payload_fraction: float
    iteration_fraction: float
    clearance_m: float

    def vector(self) -> np.ndarray:
        return np.array(
            [
                np.log10(max(self.residual_mm, RESIDUAL_FLOOR_MM)),
                np.log10(max(self.residual_ewma_mm, RESIDUAL_FLOOR_MM)),
                self.lost_fraction,
                self.temperature_change_K / 10.0,
                self.payload_fraction,
                self.iteration_fraction,
                min(self.clearance_m, 2.0),
            ]
        )


# (feature, low, high) of the globals in observation order: the env's space bounds, and what
# it clips to. Beyond them a value means nothing physical (a 1 m residual, a 200 K change).
GLOBAL_BOUNDS: tuple[tuple[str, float, float], ...] = (
    ("log10_residual_mm", float(np.log10(RESIDUAL_FLOOR_MM)), 3.0),
    ("log10_residual_ewma_mm", float(np.log10(RESIDUAL_FLOOR_MM)), 3.0),
    ("lost_fraction", 0.0, 1.0),
    ("temperature_change_per_10K", -20.0, 20.0),
    ("payload_fraction", 0.0, 10.0),
    ("iteration_fraction", 0.0, 1.0),
    ("clearance_m", 0.0, 2.0),
)


def observation_bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of one agent's observation (OBS_DIM,), block by block of the layout."""
    g_lo, g_hi = (np.array([b[i] for b in GLOBAL_BOUNDS]) for i in (1, 2))
    low = np.concatenate([np.full(P_MAX, -STEP_CLIP), np.full(P_MAX, -DEV_CLIP), np.zeros(P_MAX)])
    high = np.concatenate([np.full(P_MAX, STEP_CLIP), np.full(P_MAX, DEV_CLIP), np.ones(P_MAX)])
    return np.concatenate([low, g_lo]), np.concatenate([high, g_hi])


@dataclass(frozen=True, slots=True)
class IterationContext:
    """What the cell tells every calibrator each iteration besides the measurements."""

    iteration: int
    horizon: int
    lost_fraction: float = 0.0
    temperature_change_K: float = 0.0
    payload_fraction: float = 0.0
    clearance_m: float = 2.0
    period_s: float = 60.0  # simulated time between iterations
    air_temperature_K: float = 0.0  # the tracker's weather station, above nominal


@dataclass(frozen=True)
class AgentModel:
    """The estimator-side facts the observation needs (no truth)."""

    geom: ArmGeometry
    identifiable: np.ndarray
    trust: np.ndarray
    prior_sigma: np.ndarray
    meas_sigma_m: float

    @property
    def mask(self) -> np.ndarray:
        m = np.zeros(P_MAX, dtype=bool)
        m[self.identifiable] = True
        return m


def residual_features(
    model: AgentModel, x: np.ndarray, q: np.ndarray, points: np.ndarray
) -> tuple[np.ndarray, float]:
    """Full-length damped GN step (P_MAX,) from the residuals of (q, points), and the residual
    RMS in mm. No measurements -> zero step and NaN residual."""
    step = np.zeros(P_MAX)
    if len(q) == 0:
        return step, float("nan")
    idx = model.identifiable
    c = chain(model.geom, x, q)
    pred = c.point[0]
    r = (points - pred).reshape(-1)
    J = chain_jacobian(model.geom, x, q, c)[0].reshape(-1, N_PARAMS)[:, idx]
    step[idx] = gauss_newton_step(r, J, model.meas_sigma_m / model.prior_sigma[idx])
    rms_mm = float(np.sqrt(np.mean(np.sum((points - pred) ** 2, axis=1))) * 1e3)
    return step, rms_mm


def observation(
    step_full: np.ndarray,
    x: np.ndarray,
    mask: np.ndarray,
    trust: np.ndarray,
    prior_sigma: np.ndarray,
    g: GlobalFeatures,
) -> np.ndarray:
    """One agent's observation (OBS_DIM,) float32 in the layout of the module docstring."""
    step = np.clip(np.where(mask, step_full / trust, 0.0), -STEP_CLIP, STEP_CLIP)
    dev = np.clip(np.where(mask, x / prior_sigma, 0.0), -DEV_CLIP, DEV_CLIP)
    return np.concatenate([step, dev, mask.astype(float), g.vector()]).astype(np.float32)


def agent_observation(
    model: AgentModel,
    x: np.ndarray,
    q: np.ndarray,
    points: np.ndarray,
    ewma_mm: float,
    ctx: IterationContext,
) -> tuple[np.ndarray, float, float]:
    """Observation, residual RMS and updated residual EWMA (lambda 0.2) for one agent."""
    step, rms = residual_features(model, x, q, points)
    if np.isnan(rms):
        rms_feat = ewma_mm if np.isfinite(ewma_mm) else 1.0
        new_ewma = ewma_mm
    else:
        rms_feat = rms
        new_ewma = rms if not np.isfinite(ewma_mm) else 0.2 * rms + 0.8 * ewma_mm
    g = GlobalFeatures(
        residual_mm=rms_feat,
        residual_ewma_mm=new_ewma if np.isfinite(new_ewma) else 1.0,
        lost_fraction=ctx.lost_fraction,
        temperature_change_K=ctx.temperature_change_K,
        payload_fraction=ctx.payload_fraction,
        iteration_fraction=ctx.iteration / max(ctx.horizon, 1),
        clearance_m=ctx.clearance_m,
    )
    return observation(step, x, model.mask, model.trust, model.prior_sigma, g), rms, new_ewma


def apply_action(
    x: np.ndarray, action: np.ndarray, mask: np.ndarray, trust: np.ndarray
) -> tuple[np.ndarray, float]:
    """New estimate and the trust-region excess (mean of |a| beyond 1 over active slots)."""
    a = np.asarray(action, float)[:P_MAX]
    excess = float(
        np.sum(np.where(mask, np.maximum(np.abs(a) - 1.0, 0.0), 0.0)) / max(int(mask.sum()), 1)
    )
    dx = np.where(mask, trust * np.clip(a, -1.0, 1.0), 0.0)
    return x + dx, excess


REWARD_KINDS = ("multi_objective", "sparse", "time_weighted")


@dataclass(frozen=True)
class RewardConfig:
    kind: str = "multi_objective"  # | sparse | time_weighted (REWARD_KINDS)
    action_cost: float = 0.01
    trust_penalty: float = 0.1
    collision_penalty: float = 0.5
    # steered filters: cost per unit of error an update adds (e_new - e_prev > 0, over E_0),
    # on top of the kind's reward; 0 leaves the reward as it was
    excursion_cost: float = 0.0
    # steered filters: subtract the same reward earned by the unsteered filter on the same
    # batches (a paired baseline), so which regime a world drew cancels out of the return
    paired_baseline: bool = False

    def __post_init__(self) -> None:
        # The reward functions treat any other kind as multi_objective: refuse it instead.
        if self.kind not in REWARD_KINDS:
            raise ValueError(f"reward.kind: {self.kind!r}, expected one of {REWARD_KINDS}")


def reward(
    cfg: RewardConfig,
    e_prev_mm: float,
    e_new_mm: float,
    e_initial_mm: float,
    action: np.ndarray,
    mask: np.ndarray,
    excess: float,
    collision_fraction: float,
    iteration: int,
    horizon: int,
) -> float:
    """multi_objective: log-improvement of the true validation error minus costs.
    sparse: log(E_0 / E_T) at the last iteration only, minus costs.
    time_weighted: -(E_k / E_0) / K every iteration (the area under the convergence curve,
    so faster convergence earns more) minus costs."""
    a = np.asarray(action, float)[:P_MAX]
    cost = (
        cfg.action_cost * float(np.mean(np.where(mask, a, 0.0) ** 2))
        + cfg.trust_penalty * excess
        + cfg.collision_penalty * collision_fraction
    )
    floor = RESIDUAL_FLOOR_MM
    if cfg.kind == "sparse":
        last = iteration == horizon - 1
        gain = np.log(max(e_initial_mm, floor) / max(e_new_mm, floor)) if last else 0.0
    elif cfg.kind == "time_weighted":
        gain = -(e_new_mm / max(e_initial_mm, floor)) / horizon
    else:
        gain = np.log(max(e_prev_mm, floor) / max(e_new_mm, floor))
    return float(gain - cost)
