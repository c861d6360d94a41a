"""The suite table's references, ratio columns and verdict, on hand-made records."""

import numpy as np
import pytest

from fleetcal.experiments.suite_markdown import suite_markdown
from fleetcal.experiments.suite_report import suite_summary
from fleetcal.policies.tuning_grid import DEFAULT_CLASSICS, oracle_grid

K = 10


def _trace(level: float, fault_bump: float = 0.0) -> list[list[float]]:
    t = np.full(K + 1, level)
    t[0] = 3.0
    t[6:8] += fault_bump  # disturbance at iteration 5 is first seen at trace index 6
    return [t.tolist()]


def _records(levels: dict[str, float], tags: list[str], seeds: int = 3) -> dict:
    dist = {"type": "joint_fault", "start": 5, "duration": 0, "robots": "all"}
    out = {}
    for i in range(seeds):
        rows = {
            name: {"identity": name, "trace_mm": _trace(v * (1 + 0.1 * i), 0.5), "update_ms": 1.0}
            for name, v in levels.items()
        }
        out[("f", i)] = {
            "file": "f",
            "file_sha256": "x",
            "scenario": "f",
            "tags": tags,
            "disturbances": [dist],
            "iterations": K,
            "seed_index": i,
            "episode": 900000 + i,
            "robot_ids": ["r0"],
            "skipped": None,
            "rows": rows,
        }
    return out


def _levels(rl: float) -> dict[str, float]:
    levels = {e.name: 0.4 for e in DEFAULT_CLASSICS}
    levels["ekf"] = 0.3  # the best default
    levels |= {e.name: 0.5 for e in oracle_grid()}
    levels["lm[window 10]"] = 0.2  # the oracle's pick
    levels["rl"] = rl
    levels["rl_bank"] = 0.35
    return levels


def test_ratio_columns_and_oracle():
    s = suite_summary(_records(_levels(0.15), ["drift_fault", "static"]))
    sc = s["scenarios"][0]
    assert sc["oracle"] == "lm[window 10]"
    assert sc["references"]["best_default_e_t"] == "ekf"
    rows = {r["row"]: r for r in sc["rows"]}
    assert list(rows) == [
        *("lm", "lm_elastic", "iterative_jacobian", "ekf", "ekf_elastic", "mhe_elastic"),
        *("mhe_fading", "mhe_bank", "oracle", "rl", "rl_bank"),
    ]
    assert set(s["verdict"]) == {"oracle", "rl", "rl_bank"}

    def e_t(level):  # mean over seeds of mean(trace[1:]) with the +0.5 mm bump on 2 updates
        return np.mean([level * (1 + 0.1 * i) + 1.0 / K for i in range(3)])

    rl = rows["rl"]["ratios"]
    assert rl["e_t_vs_best_default"]["ratio"] == pytest.approx(e_t(0.15) / e_t(0.3))
    assert rl["e_t_vs_oracle"]["ratio"] == pytest.approx(e_t(0.15) / e_t(0.2))
    final = np.mean([0.15 * (1 + 0.1 * i) for i in range(3)])
    lm_final = np.mean([0.4 * (1 + 0.1 * i) for i in range(3)])
    assert rl["final_vs_lm"]["ratio"] == pytest.approx(final / lm_final)
    assert rows["oracle"]["e_t_mm"]["mean"] == pytest.approx(e_t(0.2))
    assert rows["ekf"]["ratios"]["e_t_vs_best_default"]["ratio"] == pytest.approx(1.0)
    v = s["verdict"]["rl"]
    assert v["drift_e_t_vs_best_default"]["met"]  # 0.25/0.4 < 0.8
    assert v["drift_e_t_vs_oracle"]["met"]
    assert v["static_final_vs_lm"]["met"]
    assert v["step_recovery_vs_best_classic"]["met"] is None  # no step_fault scenario
    md = suite_markdown(s)
    assert "oracle (lm[window 10])" in md and "| rl |" in md


def test_a_worse_policy_misses_the_targets():
    s = suite_summary(_records(_levels(0.45), ["drift_fault"]))
    v = s["verdict"]["rl"]
    assert not v["drift_e_t_vs_best_default"]["met"]
    assert not v["drift_e_t_vs_oracle"]["met"]
    assert v["drift_e_t_vs_best_default"]["ratios"]["f"] > 1.0
    assert v["static_final_vs_lm"]["met"] is None


def test_unpaired_seeds_are_dropped():
    recs = _records(_levels(0.15), ["static"])
    del recs[("f", 1)]["rows"]["rl"]  # rl missing on one seed: that seed leaves the table
    sc = suite_summary(recs)["scenarios"][0]
    assert sc["seeds"] == [0, 2]
    assert all(r["e_t_mm"]["n"] == 2 for r in sc["rows"])
