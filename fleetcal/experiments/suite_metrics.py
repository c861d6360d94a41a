"""The regime suite's per-episode scores and the statistics the verdict is computed from.

Pure functions on traces (trace[0] is the nominal model's error, trace[k] the error after
update k; one row per arm). A cell's episode is scored as one sample, so seeds stay paired:

- final: E_rms after the last update, mean over arms.
- E_T [Eq. 13]: mean of trace[1:] (the error after each update), mean over arms.
- worst after first convergence: max of trace[k0:], k0 the first update after which E_rms is
  under 1 mm (the paper's sub-mm criterion) and within 20 % of the lowest error the arm reached
  before the first disturbance, so the initial transient is not counted; max over the arms
  that converged; NaN if none did (the converged fraction says so).
- recovery: iterations after the scenario's disturbance (the first one listed; its end for a
  windowed one) until E_rms is back under its pre-disturbance level + 0.05 mm, mean over the
  arms it hits. An arm that never gets back counts as the iterations left in the episode (a
  lower bound) and the recovered fraction says how often that happened.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleetcal.cells.metrics import SUB_MM, bootstrap_ci, disturbance_response


@dataclass(frozen=True)
class EpisodeScore:
    final_mm: float
    e_t_mm: float
    worst_after_convergence_mm: float
    converged: float  # fraction of arms that reached sub-mm
    recovery_iterations: float | None  # None: the scenario has no disturbance inside it
    recovered: float | None  # fraction of hit arms back within the episode


def _recovery(
    traces: np.ndarray, robot_ids: Sequence[str], disturbance: Mapping[str, Any] | None
) -> tuple[float | None, float | None]:
    if disturbance is None:
        return None, None
    start = int(disturbance["start"]) + 1  # disturbance iteration s is first seen at trace s+1
    end = start + max(int(disturbance.get("duration", 0)), 1)
    hits = disturbance.get("robots", "all")
    rows = [t for t, rid in zip(traces, robot_ids, strict=True) if hits == "all" or rid in hits]
    if not rows or start >= traces.shape[1]:
        return None, None
    ref = min(max(end - 1, start), traces.shape[1] - 1)
    rec = [disturbance_response(t, start, end, "").recovery_iterations for t in rows]
    counted = [traces.shape[1] - ref if r is None else r for r in rec]
    return float(np.mean(counted)), float(np.mean([r is not None for r in rec]))


SETTLED = 1.2  # x the lowest pre-disturbance error: "converged"


def first_convergence(row: np.ndarray, settle_end: int, threshold_mm: float = SUB_MM) -> int | None:
    """First update k >= 1 with row[k] under the threshold and within SETTLED x the lowest
    error before settle_end (the first disturbance's trace index)."""
    row = np.asarray(row, float)
    floor = float(np.min(row[1 : max(settle_end, 2)]))
    ok = np.flatnonzero((row[1:] < threshold_mm) & (row[1:] <= SETTLED * floor))
    return int(ok[0]) + 1 if len(ok) else None


def score_episode(
    trace_mm: np.ndarray,
    robot_ids: Sequence[str],
    disturbance: Mapping[str, Any] | None,
    first_disturbance_start: int | None = None,
    threshold_mm: float = SUB_MM,
) -> EpisodeScore:
    """Scores of one calibrator's episode, trace_mm of shape (arms, K + 1). `disturbance` is
    the scored one; `first_disturbance_start` the earliest start of any (None: none)."""
    t = np.atleast_2d(np.asarray(trace_mm, float))
    settle_end = t.shape[1] if first_disturbance_start is None else first_disturbance_start + 1
    worst = []
    for row in t:
        k0 = first_convergence(row, settle_end, threshold_mm)
        if k0 is not None:
            worst.append(float(np.max(row[k0:])))
    rec, frac = _recovery(t, robot_ids, disturbance)
    return EpisodeScore(
        final_mm=float(np.mean(t[:, -1])),
        e_t_mm=float(np.mean(t[:, 1:])),
        worst_after_convergence_mm=max(worst) if worst else float("nan"),
        converged=len(worst) / len(t),
        recovery_iterations=rec,
        recovered=frac,
    )


METRICS = ("final_mm", "e_t_mm", "worst_after_convergence_mm", "recovery_iterations")


def stat(values: Sequence[float | None]) -> dict[str, Any]:
    """Mean, std and 95 % bootstrap CI over seeds; None and NaN are left out (n says so)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if len(v) == 0:
        return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
    lo, hi = bootstrap_ci(v)
    return {
        "mean": float(v.mean()),
        "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
        "ci95": [lo, hi],
        "n": len(v),
    }


def pick_oracle(e_t_by_row: Mapping[str, Sequence[float]]) -> str:
    """The candidate with the lowest mean E_T (first listed on a tie; NaN-only rows lose)."""
    best, best_mean = None, np.inf
    for name, values in e_t_by_row.items():
        v = np.asarray(values, float)
        m = float(np.mean(v)) if len(v) and np.all(np.isfinite(v)) else np.inf
        if m < best_mean:
            best, best_mean = name, m
    if best is None:
        raise ValueError("no oracle candidate has a finite E_T")
    return best


def best_row(means: Mapping[str, float | None]) -> str | None:
    """The row with the lowest finite mean (first listed on a tie)."""
    finite = {k: v for k, v in means.items() if v is not None and np.isfinite(v)}
    return min(finite, key=finite.__getitem__) if finite else None


def paired_ratio(
    num: Sequence[float | None],
    den: Sequence[float | None],
    resamples: int = 2000,
    seed: int = 0,
) -> dict[str, Any]:
    """mean(num) / mean(den) over the seeds where both are defined, with a paired percentile
    bootstrap 95 % CI (seeds resampled jointly, so shared world-to-world spread cancels)."""
    pairs = [
        (float(a), float(b))
        for a, b in zip(num, den, strict=True)
        if a is not None and b is not None and np.isfinite(a) and np.isfinite(b)
    ]
    if not pairs:
        return {"ratio": None, "ci95": [None, None], "n": 0}
    a, b = np.array(pairs).T
    if b.mean() <= 0:
        return {"ratio": None, "ci95": [None, None], "n": len(a)}
    ratio = float(a.mean() / b.mean())
    if len(a) == 1:
        return {"ratio": ratio, "ci95": [ratio, ratio], "n": 1}
    idx = np.random.default_rng(seed).integers(0, len(a), (resamples, len(a)))
    den_bs = b[idx].mean(axis=1)
    ok = den_bs > 0
    boot = a[idx].mean(axis=1)[ok] / den_bs[ok]
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"ratio": ratio, "ci95": [float(lo), float(hi)], "n": len(a)}
