"""The regime suite's table: per scenario and row, the scores with 95 % CIs and the target
ratios, and the verdict computed from them (pure: records in, JSON-ready dicts out).

Rows: the four classics at their default tuning, `oracle` (the grid point with the lowest mean
E_T on this scenario, named in the table; a ceiling no user can have, since it is chosen on
the seeds it is scored on) and, when present, `rl`. Only seeds where every row that ran on the
scenario ran are used, so every ratio is paired.

Reference rows of the ratios (all paired ratios of seed means, with a paired bootstrap CI):
E_T vs the default classic with the lowest mean E_T, and vs the oracle; final vs default LM;
worst error after convergence and recovery iterations vs the default classic lowest on that
score.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from fleetcal.experiments.suite_metrics import (
    METRICS,
    EpisodeScore,
    best_row,
    paired_ratio,
    pick_oracle,
    score_episode,
    stat,
)
from fleetcal.policies.tuning_grid import DEFAULT_CLASSICS, oracle_grid

DEFAULTS = [e.name for e in DEFAULT_CLASSICS]
LEARNED = ("rl", "rl_bank")  # the policy steering one filter; the learned bank selector
ORACLE = "oracle"
RATIOS = {
    "e_t_vs_best_default": ("e_t_mm", "best_default_e_t"),
    "e_t_vs_oracle": ("e_t_mm", ORACLE),
    "final_vs_lm": ("final_mm", "lm"),
    "worst_vs_best_classic": ("worst_after_convergence_mm", "best_default_worst"),
    "recovery_vs_best_classic": ("recovery_iterations", "best_default_recovery"),
}


def _values(scores: list[EpisodeScore], metric: str) -> list[float | None]:
    return [getattr(s, metric) for s in scores]


def _mean(scores: list[EpisodeScore], metric: str) -> float | None:
    return stat(_values(scores, metric))["mean"]


def score_row(rec: dict[str, Any], row: str) -> EpisodeScore:
    """One row of a suite record scored (also `fleetcal tune`'s objective). The scored
    disturbance is the first one listed in the scenario file."""
    ds = rec["disturbances"]
    first = min((int(d["start"]) for d in ds), default=None)
    return score_episode(
        rec["rows"][row]["trace_mm"], rec["robot_ids"], ds[0] if ds else None, first
    )


def summarize_scenario(records: list[dict[str, Any]]) -> dict[str, Any]:
    """One scenario's records (one per seed) -> its table rows, references and ratios."""
    ok = [r for r in records if not r["skipped"]]
    known = {*DEFAULTS, *(e.name for e in oracle_grid()), *LEARNED}  # others: ignored
    names = known & set().union(*(set(r["rows"]) for r in ok)) if ok else set()
    ok = [r for r in ok if names <= set(r["rows"])]
    if not ok:
        raise ValueError(f"{records[0]['file']}: no seed where every row ran")
    if not set(DEFAULTS) <= names:
        raise ValueError(f"{records[0]['file']}: the default classics did not all run")
    grid = [n for n in [*DEFAULTS, *(e.name for e in oracle_grid())] if n in names]
    ok = sorted(ok, key=lambda r: r["seed_index"])
    scores = {n: [score_row(r, n) for r in ok] for n in names}
    oracle_of = pick_oracle({n: _values(scores[n], "e_t_mm") for n in grid})
    table = [*DEFAULTS, ORACLE, *(n for n in LEARNED if n in names)]
    scores[ORACLE] = scores[oracle_of]
    refs = {
        "best_default_e_t": best_row({n: _mean(scores[n], "e_t_mm") for n in DEFAULTS}),
        "best_default_worst": best_row(
            {n: _mean(scores[n], "worst_after_convergence_mm") for n in DEFAULTS}
        ),
        "best_default_recovery": best_row(
            {n: _mean(scores[n], "recovery_iterations") for n in DEFAULTS}
        ),
        ORACLE: ORACLE,
        "lm": "lm",
    }
    rows = []
    for n in table:
        s = scores[n]
        row: dict[str, Any] = {"row": n, **{m: stat(_values(s, m)) for m in METRICS}}
        row["converged_fraction"] = stat([x.converged for x in s])["mean"]
        row["recovered_fraction"] = stat([x.recovered for x in s])["mean"]
        row["ratios"] = {}
        for key, (metric, ref_key) in RATIOS.items():
            ref = refs[ref_key]
            row["ratios"][key] = (
                paired_ratio(_values(s, metric), _values(scores[ref], metric))
                if ref is not None
                else {"ratio": None, "ci95": [None, None], "n": 0}
            )
        if n in names:
            row["update_ms"] = stat([r["rows"][n]["update_ms"] for r in ok])["mean"]
        rows.append(row)
    grid_e_t = {n: stat(_values(scores[n], "e_t_mm")) for n in grid}
    return {
        "file": records[0]["file"],
        "scenario": records[0]["scenario"],
        "tags": records[0]["tags"],
        "disturbance": (records[0]["disturbances"] or [None])[0],
        "seeds": [r["seed_index"] for r in ok],
        "skipped_seeds": [r["seed_index"] for r in records if r["skipped"]],
        "oracle": oracle_of,
        "references": {k: v for k, v in refs.items() if k not in (ORACLE, "lm")},
        "rows": rows,
        "grid_e_t_mm": grid_e_t,
    }


TARGETS = (
    # key, tag the target applies to, ratio key, threshold, rule
    ("drift_e_t_vs_best_default", "drift_fault", "e_t_vs_best_default", 0.8, "all"),
    ("drift_e_t_vs_oracle", "drift_fault", "e_t_vs_oracle", 1.0, "half"),
    ("static_final_vs_lm", "static", "final_vs_lm", 1.1, "all"),
    ("worst_vs_best_classic", None, "worst_vs_best_classic", 1.0, "all"),
    ("step_recovery_vs_best_classic", "step_fault", "recovery_vs_best_classic", 0.5, "all"),
)


def verdict(summaries: list[dict[str, Any]], row: str) -> dict[str, Any]:
    """Each target of issue 11 for one row: the per-scenario ratios and whether it is met
    (`all`: on every scenario of the tag; `half`: on at least half). A scenario where the
    ratio is undefined (e.g. no row converged) counts as not met; met is None without any
    scenario of the tag."""
    out = {}
    for key, tag, ratio, limit, rule in TARGETS:
        per = {}
        for s in summaries:
            if tag is not None and tag not in s["tags"]:
                continue
            r = next((x for x in s["rows"] if x["row"] == row), None)
            if r is not None:
                per[s["file"]] = r["ratios"][ratio]["ratio"]
        hits = [v is not None and v <= limit for v in per.values()]
        met = None
        if hits:
            met = all(hits) if rule == "all" else 2 * sum(hits) >= len(hits)
        out[key] = {"limit": limit, "rule": rule, "ratios": per, "hits": sum(hits), "met": met}
    return out


def suite_summary(records: dict[tuple[str, int], dict[str, Any]]) -> dict[str, Any]:
    by_file: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for (f, _), rec in sorted(records.items()):
        by_file[f].append(rec)
    summaries = [summarize_scenario(recs) for recs in by_file.values()]
    ran = {r["row"] for s in summaries for r in s["rows"]}
    candidates = [ORACLE, *(n for n in LEARNED if n in ran)]
    return {
        "schema": "fleetcal.suite/1",
        "scenarios": summaries,
        "verdict": {c: verdict(summaries, c) for c in candidates},
    }
