"""The suite summary as markdown: an E_T overview, one table per scenario and the verdict."""

from __future__ import annotations

from typing import Any

from fleetcal.experiments.suite_report import RATIOS, TARGETS

RATIO_HEADS = {
    "e_t_vs_best_default": "E_T / best default",
    "e_t_vs_oracle": "E_T / oracle",
    "final_vs_lm": "final / lm",
    "worst_vs_best_classic": "worst / best classic",
    "recovery_vs_best_classic": "recovery / best classic",
}
TARGET_TEXT = {
    "drift_e_t_vs_best_default": "drift and fault: E_T <= 0.8 x best default classic (every one)",
    "drift_e_t_vs_oracle": "drift and fault: E_T <= 1.0 x oracle (at least half)",
    "static_final_vs_lm": "static: final E_rms <= 1.1 x lm (every one)",
    "worst_vs_best_classic": "worst after convergence <= best classic (every scenario)",
    "step_recovery_vs_best_classic": "step fault: recovery <= 0.5 x best classic (every one)",
}


def _num(x: float | None, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _cell(st: dict[str, Any], digits: int = 3) -> str:
    if st["mean"] is None:
        return "n/a"
    if st["n"] < 2:  # one seed: no interval to show
        return f"{st['mean']:.{digits}f}"
    lo, hi = st["ci95"]
    return f"{st['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _ratio(r: dict[str, Any]) -> str:
    if r["ratio"] is None:
        return "n/a"
    if r["n"] < 2:
        return f"{r['ratio']:.2f}"
    lo, hi = r["ci95"]
    return f"{r['ratio']:.2f} [{lo:.2f}, {hi:.2f}]"


def _label(row: str, scenario: dict[str, Any]) -> str:
    return f"oracle ({scenario['oracle']})" if row == "oracle" else row


def overview(summary: dict[str, Any]) -> str:
    """Mean E_T (mm) per scenario and row; the oracle's grid point in brackets."""
    scen = summary["scenarios"]
    rows = [r["row"] for r in scen[0]["rows"]] if scen else []
    head = "| scenario | seeds | " + " | ".join(rows) + " | oracle's grid point |"
    lines = [head, "|" + "---|" * (len(rows) + 3)]
    for s in scen:
        by = {r["row"]: r for r in s["rows"]}
        vals = [_num(by[n]["e_t_mm"]["mean"]) if n in by else "" for n in rows]
        lines.append(
            f"| {s['file']} | {len(s['seeds'])} | " + " | ".join(vals) + f" | {s['oracle']} |"
        )
    return "\n".join(lines)


def scenario_table(s: dict[str, Any]) -> str:
    d = s["disturbance"]
    dist = f"{d['type']} at {d['start']}" if d else "none"
    tags = ", ".join(s["tags"]) or "untagged"
    lines = [
        f"### {s['file']} ({tags}; scored disturbance: {dist}; {len(s['seeds'])} seeds)",
        "",
        "| row | final mm | E_T mm | worst after conv. mm | recovery it. | "
        + " | ".join(RATIO_HEADS[k] for k in RATIOS)
        + " |",
        "|" + "---|" * (5 + len(RATIOS)),
    ]
    for r in s["rows"]:
        worst = _cell(r["worst_after_convergence_mm"])
        if r["converged_fraction"] is not None and r["converged_fraction"] < 1:
            worst += f" ({r['converged_fraction']:.0%} conv.)"
        rec = _cell(r["recovery_iterations"], 1)
        if r["recovered_fraction"] is not None:
            rec += f" ({r['recovered_fraction']:.0%} rec.)"
        lines.append(
            f"| {_label(r['row'], s)} | {_cell(r['final_mm'])} | {_cell(r['e_t_mm'])} | {worst} "
            f"| {rec} | " + " | ".join(_ratio(r["ratios"][k]) for k in RATIOS) + " |"
        )
    return "\n".join(lines)


def verdict_table(summary: dict[str, Any]) -> str:
    rows = list(summary["verdict"])
    lines = ["| target | " + " | ".join(rows) + " |", "|" + "---|" * (len(rows) + 1)]
    for key, *_ in TARGETS:
        cells = []
        for row in rows:
            v = summary["verdict"][row][key]
            if v["met"] is None:
                cells.append("no scenario")
                continue
            word = "met" if v["met"] else "missed"
            cells.append(f"{word} ({v['hits']}/{len(v['ratios'])})")
        lines.append(f"| {TARGET_TEXT[key]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def suite_markdown(summary: dict[str, Any]) -> str:
    parts = [
        "## E_T (mm, mean over seeds)",
        "",
        overview(summary),
        "",
        "## Targets (computed from the ratio columns)",
        "",
        verdict_table(summary),
        "",
        "## Per scenario (mean [95 % bootstrap CI]; ratios: paired ratio of means [95 % CI])",
        "",
    ]
    for s in summary["scenarios"]:
        parts += [scenario_table(s), ""]
    return "\n".join(parts)
