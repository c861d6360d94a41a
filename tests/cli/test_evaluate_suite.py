"""`fleetcal evaluate --suite` end to end: 2 seeds x 2 scenarios, every row in the table."""

import json
from pathlib import Path

from fleetcal.cli.main import main

TINY = """# Tests {what}
name: {name}
tags: [{tags}]
seed: {seed}
iterations: 4
cell:
  robots:
    - {{id: r0, model: {robot}}}
poses: {{program: grid, count: 16, per_iteration: 8}}
validation: {{count: 5, iso_cycles: 2}}
disturbances:
  - {{type: joint_fault, start: 2, joint: 2, offset_deg: 0.1, robots: [r0]}}
"""


def _suite(tmp_path: Path) -> Path:
    d = tmp_path / "suite"
    d.mkdir()
    (d / "a.yaml").write_text(
        TINY.format(what="a", name="tiny_a", tags="drift_fault, step_fault", seed=1, robot="ur5")
    )
    (d / "b.yaml").write_text(
        TINY.format(what="b", name="tiny_b", tags="static", seed=2, robot="irb120")
    )
    (d / "c.yaml").write_text(
        TINY.format(what="c", name="tiny_c", tags="static", seed=3, robot="ur5")
    )
    return d


def test_suite_table_has_every_row(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["evaluate", "--suite", str(_suite(tmp_path)), "--seeds", "2"]
    args += ["--scenarios", "a,b", "--out", str(out)]
    assert main(args) == 0
    summary = json.loads((out / "suite.json").read_text())
    assert [s["file"] for s in summary["scenarios"]] == ["a", "b"]
    for s in summary["scenarios"]:
        assert s["seeds"] == [0, 1]
        rows = [r["row"] for r in s["rows"]]
        assert rows == [
            *("lm", "lm_elastic", "iterative_jacobian", "ekf", "ekf_elastic", "mhe_elastic"),
            *("mhe_fading", "mhe_bank", "oracle", "rl", "rl_bank"),
        ]
    lines = (out / "suite.md").read_text().splitlines()
    for row in (
        "| lm |",
        "| lm_elastic |",
        "| iterative_jacobian |",
        "| ekf |",
        "| ekf_elastic |",
        "| mhe_elastic |",
        "| mhe_fading |",
        "| mhe_bank |",
        "| oracle (",
        "| rl |",
        "| rl_bank |",
    ):
        assert sum(ln.startswith(row) and "[" in ln for ln in lines) == 2, row
    assert set(summary["verdict"]) == {"oracle", "rl", "rl_bank"}
    printed = capsys.readouterr().out
    assert "| a | 2 |" in printed and "| b | 2 |" in printed
    # Resumed with nothing missing: no episode runs again and the table is the same.
    assert main([*args, "--resume"]) == 0
    assert "0 jobs" in capsys.readouterr().out
    assert json.loads((out / "suite.json").read_text())["scenarios"] == summary["scenarios"]


def test_rl_added_later_reuses_the_classics(tmp_path, capsys):
    out = tmp_path / "out"
    base = ["evaluate", "--suite", str(_suite(tmp_path)), "--seeds", "1", "--scenarios", "c"]
    assert main([*base, "--out", str(out), "--no-rl"]) == 0
    first = json.loads((out / "suite.json").read_text())["scenarios"][0]
    assert [r["row"] for r in first["rows"]][-1] == "oracle"
    capsys.readouterr()
    assert main([*base, "--out", str(out), "--resume"]) == 0
    assert "1 jobs" in capsys.readouterr().out
    second = json.loads((out / "suite.json").read_text())["scenarios"][0]
    assert [r["row"] for r in second["rows"]][-2:] == ["rl", "rl_bank"]
    assert second["rows"][0]["e_t_mm"] == first["rows"][0]["e_t_mm"]  # paired: same worlds


def test_bad_suite_folder_exits_2(tmp_path, capsys):
    assert main(["evaluate", "--suite", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "--suite" in capsys.readouterr().err


def test_an_unknown_scenario_name_is_named_first(tmp_path, capsys):
    argv = ["evaluate", "--suite", str(_suite(tmp_path)), "--scenarios", "nope"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert (
        ": unknown ['nope']; expected names from" in err and "--scenarios: " in err
    )  # named first


def test_a_start_without_resume_sets_the_earlier_records_aside(tmp_path, capsys):
    out = tmp_path / "out"
    base = ["evaluate", "--suite", str(_suite(tmp_path)), "--seeds", "1", "--no-rl"]
    assert main([*base, "--scenarios", "c", "--out", str(out)]) == 0
    first = (out / "episodes.jsonl").read_text()
    capsys.readouterr()
    assert main([*base, "--scenarios", "c", "--out", str(out)]) == 0
    said = " ".join(capsys.readouterr().out.split())
    assert "held 1 records of an earlier run: starting over; they are kept in" in said
    assert (out / "episodes.earlier.jsonl").read_text() == first
    (out / "episodes.jsonl").write_text("")  # a start stopped before its first record
    assert main([*base, "--scenarios", "c", "--out", str(out)]) == 0
    assert (out / "episodes.earlier.jsonl").read_text() == first  # not replaced by nothing
    assert main([*base, "--scenarios", "c", "--out", str(out)]) == 0
    assert (out / "episodes.earlier.jsonl").read_text() == first  # nor by the next one
    assert len((out / "episodes.earlier.2.jsonl").read_text().splitlines()) == 1
    assert main([*base, "--scenarios", "c,c", "--out", str(out)]) == 2
