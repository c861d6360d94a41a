"""Summaries of a results document: pure functions from the saved JSON to table rows.

Samples are (episode, robot) pairs, grouped by calibrator and robot model; in a cell with
several arms of one model, by calibrator and arm (``robot`` then reads ``ur5_a (ur5)``).
Disturbance iteration s changes the truth first seen at trace index s + 1.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from fleetcal.cells.metrics import (
    MIN_CI_SAMPLES,
    SUB_MM,
    bootstrap_ci,
    contraction_ratio,
    disturbance_response,
    episode_mean_and_variance,
    iterations_to,
)


@dataclass
class Stat:
    mean: float
    std: float
    lo: float
    hi: float
    n: int

    @staticmethod
    def of(values: list[float], seed: int = 0) -> Stat:
        v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
        if len(v) == 0:
            return Stat(float("nan"), float("nan"), float("nan"), float("nan"), 0)
        lo, hi = bootstrap_ci(v, seed=seed)
        return Stat(float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0, lo, hi, len(v))

    def as_dict(self) -> dict:
        """No interval from fewer than MIN_CI_SAMPLES samples, as the printed tables show none:
        a bootstrap of two samples is about their range, far narrower than 95 %. Without
        samples mean and std are None (not NaN)."""
        few = self.n < MIN_CI_SAMPLES
        ci = [None, None] if few else [self.lo, self.hi]
        if self.n == 0:  # no sample, no figure: None, which JSON can say (NaN it cannot)
            return {"mean": None, "std": None, "ci95": ci, "n": 0}
        return {"mean": self.mean, "std": self.std, "ci95": ci, "n": self.n}


@dataclass
class GroupSummary:
    calibrator: str
    model: str
    initial: Stat
    final: Stat
    e_t: Stat
    var_e: Stat
    rho: Stat
    sub_mm_iterations: Stat  # iterations to first get below 1 mm, over those that did
    sub_mm_reached: float  # fraction that was ever below 1 mm
    sub_mm_final: float  # fraction that ends below 1 mm
    iso_ap: Stat
    iso_rp: Stat
    update_ms: Stat
    extrapolation: Stat = field(default_factory=lambda: Stat.of([]))
    crb: Stat = field(default_factory=lambda: Stat.of([]))
    crb_extrapolation: Stat = field(default_factory=lambda: Stat.of([]))
    disturbances: list[dict] = field(default_factory=list)
    robot: str = ""  # the row label: the model, or "arm (model)" when a model has several arms


def _disturbance_rows(
    traces: list[np.ndarray], ids: list[str], disturbances: list[dict]
) -> list[dict]:
    """One row per disturbance that starts inside the episode, over the robots it hits."""
    rows = []
    for d in disturbances:
        start = int(d["start"]) + 1
        end = start + max(int(d.get("duration", 0)), 1)
        hit = [
            t
            for t, rid in zip(traces, ids, strict=True)
            if d.get("robots", "all") == "all" or rid in d["robots"]
        ]
        if not hit or start >= len(traces[0]):
            continue
        resp = [disturbance_response(t, start, end, d["type"]) for t in hit]
        rec = [r.recovery_iterations for r in resp]
        rows.append(
            {
                "type": d["type"],
                "start": int(d["start"]),
                "worst_mm": Stat.of([r.worst_mm for r in resp]).as_dict(),
                "recovery_iterations": Stat.of([x for x in rec if x is not None]).as_dict(),
                "recovered_fraction": float(np.mean([x is not None for x in rec])) if rec else 0.0,
            }
        )
    return rows


def _robot_labels(doc: dict) -> dict[str, str]:
    """Arm id -> row label of a results document's cell (row_labels)."""
    return row_labels({rb["id"]: rb["model"] for ep in doc["episodes"][:1] for rb in ep["robots"]})


def row_labels(arms: dict[str, str]) -> dict[str, str]:
    """Arm id -> row label: the model alone unless the cell has several arms of that model,
    then "arm (model)". `fleetcal run`, `report` and `evaluate` label their rows so."""
    per_model = defaultdict(int)
    for model in arms.values():
        per_model[model] += 1
    return {a: (m if per_model[m] == 1 else f"{a} ({m})") for a, m in arms.items()}


def summarize(doc: dict) -> list[GroupSummary]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    order: list[tuple[str, str]] = []
    labels = _robot_labels(doc)
    for ep in doc["episodes"]:
        for rb in ep["robots"]:
            key = (ep["calibrator"], labels.get(rb["id"], rb["model"]))
            if key not in groups:
                order.append(key)
            groups[key].append(rb)
    disturbances = doc["scenario"].get("disturbances", [])
    out = []
    for key in order:
        rbs = groups[key]
        traces = [np.asarray(r["trace_mm"], float) for r in rbs]
        et_var = [episode_mean_and_variance(t[1:]) for t in traces]
        sub = [iterations_to(t) for t in traces]
        out.append(
            GroupSummary(
                calibrator=key[0],
                model=rbs[0]["model"],
                initial=Stat.of([t[0] for t in traces]),
                final=Stat.of([t[-1] for t in traces]),
                e_t=Stat.of([e for e, _ in et_var]),
                var_e=Stat.of([v for _, v in et_var]),
                rho=Stat.of([contraction_ratio(t) for t in traces]),
                sub_mm_iterations=Stat.of([s for s in sub if s is not None]),
                sub_mm_reached=float(np.mean([s is not None for s in sub])),
                sub_mm_final=float(np.mean([t[-1] < SUB_MM for t in traces])),
                iso_ap=Stat.of([float(np.mean(r["iso_ap_mm"])) for r in rbs]),
                iso_rp=Stat.of([float(np.mean(r["iso_rp_mm"])) for r in rbs]),
                update_ms=Stat.of([r["update_ms_mean"] for r in rbs]),
                extrapolation=Stat.of([r.get("extrapolation_mm") for r in rbs]),
                crb=Stat.of([r.get("crb_mm") for r in rbs]),
                crb_extrapolation=Stat.of([r.get("crb_extrapolation_mm") for r in rbs]),
                disturbances=_disturbance_rows(traces, [r["id"] for r in rbs], disturbances),
                robot=key[1],
            )
        )
    return out


def summary_document(doc: dict) -> list[dict]:
    rows = []
    for g in summarize(doc):
        rows.append(
            {
                "calibrator": g.calibrator,
                "model": g.model,
                "robot": g.robot,
                "initial_mm": g.initial.as_dict(),
                "final_mm": g.final.as_dict(),
                "E_T_mm": g.e_t.as_dict(),
                "Var_E_mm2": g.var_e.as_dict(),
                "rho": g.rho.as_dict(),
                "iterations_to_sub_mm": g.sub_mm_iterations.as_dict(),
                "sub_mm_reached_fraction": g.sub_mm_reached,
                "sub_mm_final_fraction": g.sub_mm_final,
                "iso_ap_mm": g.iso_ap.as_dict(),
                "iso_rp_mm": g.iso_rp.as_dict(),
                "update_ms": g.update_ms.as_dict(),
                "extrapolation_mm": g.extrapolation.as_dict(),
                "crb_mm": g.crb.as_dict(),
                "crb_extrapolation_mm": g.crb_extrapolation.as_dict(),
                "disturbances": g.disturbances,
            }
        )
    return rows
