"""Calibration metrics (paper equation numbers in brackets). Pure functions on arrays, SI in,
millimetres out where the name says `_mm`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EWMA_LAMBDA = 0.2
SUB_MM = 1.0
RECOVERY_TOL_MM = 0.05


def e_rms_mm(true_points: np.ndarray, predicted: np.ndarray) -> float:
    """[Eq. 8] RMS of the tool-point position error over the validation poses, mm."""
    d = np.linalg.norm(np.asarray(true_points) - np.asarray(predicted), axis=-1)
    return float(np.sqrt(np.mean(d**2)) * 1e3)


def episode_mean_and_variance(trace_mm: np.ndarray) -> tuple[float, float]:
    """[Eq. 13, 14] E_T = mean of E_rms over the episode and Var(E) around it."""
    t = np.asarray(trace_mm, float)
    return float(t.mean()), float(t.var())


def ewma(values: np.ndarray, lam: float = EWMA_LAMBDA) -> np.ndarray:
    """[Eq. 9] z_k = lam * r_k + (1 - lam) * z_{k-1}, z_0 = r_0; NaN inputs hold the last z."""
    out = np.empty(len(values))
    z = np.nan
    for k, r in enumerate(values):
        if np.isnan(z):
            z = r
        elif not np.isnan(r):
            z = lam * r + (1 - lam) * z
        out[k] = z
    return out


def contraction_ratio(trace_mm: np.ndarray, floor_mm: float | None = None) -> float:
    """[Eq. 12] Geometric-mean per-iteration contraction of the error while it converges.

    Measured on the validation error rather than the parameter error: with redundant
    parameterisations (j1_dd vs base_dz) the parameter error is not unique, the position error
    is. The convergent phase ends when the error first reaches 1.1 x its final floor.
    """
    t = np.asarray(trace_mm, float)
    if len(t) < 2 or t[0] <= 0:
        return float("nan")
    floor = float(np.min(t)) if floor_mm is None else floor_mm
    reached = np.flatnonzero(t <= 1.1 * floor)
    k = int(reached[0]) if len(reached) else len(t) - 1
    k = max(k, 1)
    return float((max(t[k], 1e-12) / t[0]) ** (1.0 / k))


def iterations_to(trace_mm: np.ndarray, threshold_mm: float = SUB_MM) -> int | None:
    """First iteration (1-based count of updates) at which E_rms is below the threshold."""
    below = np.flatnonzero(np.asarray(trace_mm) < threshold_mm)
    return int(below[0]) if len(below) else None


@dataclass(frozen=True)
class DisturbanceResponse:
    label: str
    start: int
    worst_mm: float
    recovery_iterations: int | None  # None: not back within the episode


def disturbance_response(
    trace_mm: np.ndarray, start: int, end: int, label: str, tol_mm: float = RECOVERY_TOL_MM
) -> DisturbanceResponse:
    """Worst E_rms from the disturbance's start until recovery, and the recovery time.

    Recovery = iterations from the reference point (the end of a windowed disturbance, the start
    of a step change, i.e. end == start + 1) until E_rms is back under the pre-disturbance
    level + tol. trace_mm[k] is the error after update k.
    """
    t = np.asarray(trace_mm, float)
    if start >= len(t):
        return DisturbanceResponse(label, start, float("nan"), None)
    pre = t[start - 1] if start > 0 else t[0]
    ref = min(max(end - 1, start), len(t) - 1)
    back = np.flatnonzero(t[ref:] <= pre + tol_mm)
    rec = int(back[0]) if len(back) else None
    stop = len(t) if rec is None else ref + rec + 1
    worst = float(np.max(t[start : max(stop, start + 1)]))
    return DisturbanceResponse(label, start, worst, rec)


def iso9283(attained: np.ndarray, commanded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ISO 9283 AP and RP (mm) per cube pose from attained (cycles, P, 3), commanded (P, 3).

    AP = ||mean(x_j) - x_c||; RP = mean(l_j) + 3 S_l with l_j = ||x_j - mean(x)||.
    """
    mean = attained.mean(axis=0)
    ap = np.linalg.norm(mean - commanded, axis=-1)
    dev = np.linalg.norm(attained - mean, axis=-1)
    rp = dev.mean(axis=0) + 3 * dev.std(axis=0, ddof=1)
    return ap * 1e3, rp * 1e3


#: fewer samples than this and a percentile bootstrap interval covers far less than its level
#: (two samples give about their range): tables print no interval then
MIN_CI_SAMPLES = 5


def ci_text(lo: float, hi: float, n: int, digits: int = 3) -> str:
    """The interval as tables print it: '-' without samples, and no interval from too few."""
    if n == 0:
        return "-"
    if n < MIN_CI_SAMPLES:
        return f"n={n}: too few"
    return f"[{lo:.{digits}f}, {hi:.{digits}f}]"


def bootstrap_ci(
    values: np.ndarray, level: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean over seeds (fixed seed: reproducible)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1:
        return float(v[0]), float(v[0])
    rng = np.random.default_rng(seed)
    means = rng.choice(v, (resamples, len(v)), replace=True).mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)
