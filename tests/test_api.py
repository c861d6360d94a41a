"""The notebook API: `fleetcal.run` returns results without writing; the example script runs;
`import fleetcal` stays cheap and `import fleetcal.cells` never pulls the upper layers in."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_run_returns_results_and_writes_nothing(tmp_path, monkeypatch):
    import fleetcal

    monkeypatch.chdir(tmp_path)
    res = fleetcal.run("quickstart", episodes=2, iterations=4, calibrators=["lm", "ekf"])
    assert list(tmp_path.iterdir()) == []  # nothing written unless asked
    assert [(e["calibrator"], e["episode"]) for e in res.episodes] == [
        ("lm", 0), ("lm", 1), ("ekf", 0), ("ekf", 1),
    ]  # fmt: skip
    rows = res.table()
    assert [r["calibrator"] for r in rows] == ["lm", "ekf"]
    assert all(r["final_mm"]["n"] == 2 and r["final_mm"]["mean"] < r["initial_mm"]["mean"]
               for r in rows)  # fmt: skip
    assert rows[0]["final_mm"]["ci95"] == [None, None]  # two samples: no interval, as printed
    doc = json.loads(res.to_json())
    assert doc["schema"] == "fleetcal.results/1" and len(doc["episodes"]) == 4
    assert "lm/ur5" in repr(res) and res.final_mm()["ekf/ur5"] == rows[1]["final_mm"]["mean"]
    path = res.write(tmp_path / "out", plots=False)
    assert json.loads(path.read_text())["episodes"] == doc["episodes"]


def test_same_seeds_same_numbers_as_the_cli_runner():
    import fleetcal
    from fleetcal.experiments.runner import RunRequest, run_scenario

    a = fleetcal.run("quickstart", episodes=1, iterations=3, calibrators=["lm"])
    b = run_scenario(RunRequest("quickstart", 1, 3, None, ["lm"]))
    assert a.episodes[0]["robots"][0]["trace_mm"] == b["episodes"][0]["robots"][0]["trace_mm"]


def test_load_scenario_accepts_a_dict():
    import fleetcal
    from fleetcal.cells.errors import ConfigError

    sc = {
        "name": "from_a_dict",
        "episodes": 1,
        "iterations": 2,
        "cell": {"robots": [{"id": "r0", "model": "irb120"}]},
        "poses": {"program": "grid", "count": 27, "per_iteration": 4},
        "validation": {"count": 5},
    }
    loaded = fleetcal.load_scenario(sc)
    assert loaded.scenario.name == "from_a_dict" and loaded.robots[0].name == "irb120"
    with pytest.raises(ConfigError, match="iterations"):
        fleetcal.load_scenario({**sc, "iterations": "many"})
    bad_option = [{"name": "lm", "kind": "lm", "options": {"windw": 5}}]
    with pytest.raises(ConfigError, match=r"calibrators\.0\.options\.windw"):
        fleetcal.load_scenario({**sc, "calibrators": bad_option})
    res = fleetcal.run(sc, calibrators=["lm"])
    assert res.doc["scenario_file"] is None and len(res.episodes) == 1


def test_example_script_runs(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "two_calibrators.py"), str(tmp_path / "plots")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "lm   ur5: final E_rms" in proc.stdout and "ekf  ur5: final E_rms" in proc.stdout
    assert (tmp_path / "plots" / "convergence.png").is_file()


def test_import_is_lazy():
    code = (
        "import sys, fleetcal, fleetcal.cells.scenario_loader\n"
        "print(fleetcal.__version__)\n"
        "print(sorted(m for m in sys.modules if m.startswith('fleetcal.')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    assert out.splitlines()[0] == "0.1.0"
    loaded = out.splitlines()[1]
    for upper in ("fleetcal.experiments", "fleetcal.bench", "fleetcal.cli", "fleetcal.api"):
        assert upper not in loaded, loaded


def test_final_mm_keeps_every_robot_of_a_cell():
    """Two arms of one model are two rows (keyed by id; by model the second hid the first)."""
    import fleetcal

    res = fleetcal.run("multi_robot_cell", episodes=1, iterations=2, calibrators=["lm"])
    rows = res.table()
    assert len({r["model"] for r in rows}) < len(rows)  # the cell repeats a model
    assert res.final_mm() == {f"lm/{r['robot']}": r["final_mm"]["mean"] for r in rows}


@pytest.mark.parametrize("bad", [3, None, ["quickstart"]])
def test_a_scenario_of_another_type_names_the_argument(bad):
    import fleetcal

    with pytest.raises(TypeError, match=r"^scenario: expected a shipped scenario's name"):
        fleetcal.run(bad)


def test_a_table_without_samples_says_none_not_nan():
    import fleetcal

    res = fleetcal.run("quickstart", episodes=1, iterations=2, calibrators=["none"])
    (row,) = res.table()
    assert row["iterations_to_sub_mm"] == {"mean": None, "std": None, "ci95": [None, None], "n": 0}
    json.dumps(res.table(), allow_nan=False)  # every figure is a number or null


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"progress": 3}, "'progress' a callable progress(done, total)"),
        ({"address": "ray://x:1"}, "'address' a Ray cluster's address needs engine='ray'"),
    ],
)
def test_run_arguments_are_checked_before_any_episode(kwargs, field):
    import fleetcal
    from fleetcal.cells.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        fleetcal.run("quickstart", episodes=1, iterations=2, calibrators=["lm"], **kwargs)
    assert field in str(exc.value)


def test_errors_and_warnings_name_run_arguments_not_command_line_options():
    import warnings

    import fleetcal
    from fleetcal.cells.errors import ConfigError

    with pytest.raises(ConfigError, match=r"field 'calibrators' unknown calibrator 'lmx'"):
        fleetcal.run("quickstart", episodes=1, iterations=2, calibrators=["lmx"])
    with pytest.raises(ConfigError, match=r"field 'engine' one of \['local', 'ray'\]"):
        fleetcal.run("quickstart", episodes=1, iterations=2, engine="dask")
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        fleetcal.run("multi_robot_cell", episodes=1, iterations=2, calibrators=["lm"])
    lines = [str(w.message) for w in said]
    assert any(line.startswith("iterations=2 ends before") for line in lines), lines
    assert not any("--" in line for line in lines), lines
