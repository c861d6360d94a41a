"""Where results go and what overrides may say: an unusable folder, a count beyond the file's
bounds or a calibrator named twice is one line before any episode runs; a re-run says what
it replaces; a damaged results.json is refused, not tabled."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fleetcal import api
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import int_list
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.report import load_results
from fleetcal.experiments.suite import read_records

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))
SMALL = ("--episodes", "1", "--iterations", "2", "--calibrators", "lm")


def _cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=300, cwd=cwd)


def _fail(*argv: str, cwd: Path) -> str:
    proc = _cli(*argv, cwd=cwd)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out and "━" not in out, out  # no progress bar: nothing ran
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return " ".join(lines[0].split())


def test_an_out_folder_that_cannot_be_one_is_refused_before_the_run(tmp_path):
    (tmp_path / "afile").write_text("x")
    err = _fail("run", "quickstart", *SMALL, "--out", "afile", cwd=tmp_path)
    assert "afile" in err and "--out" in err and "not a folder" in err
    err = _fail("run", "quickstart", *SMALL, "--out", "afile/sub", cwd=tmp_path)
    assert "--out" in err and "cannot create" in err
    assert not (tmp_path / "runs").exists()


def test_counts_beyond_the_files_bounds_and_a_calibrator_twice(tmp_path):
    err = _fail("run", "quickstart", "--iterations", "999999999", cwd=tmp_path)
    assert "iterations" in err and "<= 100000" in err
    err = _fail("run", "quickstart", "--calibrators", "lm,ekf,lm", cwd=tmp_path)
    assert "--calibrators" in err and "['lm']" in err
    assert "at most" in _fail("run", "quickstart", "--workers", "100000", cwd=tmp_path)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"episodes": 0}, "episodes"),
        ({"episodes": True}, "episodes"),
        ({"episodes": 2.5}, "episodes"),
        ({"iterations": 0}, "iterations"),
        ({"calibrators": "lm"}, "calibrators"),
        ({"calibrators": []}, "calibrators"),
        ({"workers": 0}, "workers"),
    ],
)
def test_api_arguments_are_held_to_the_same_rules(kwargs, field):
    args = {"episodes": 1, "iterations": 1, "calibrators": ["lm"], **kwargs}
    with pytest.raises(ConfigError) as e:
        api.run("quickstart", **args)
    assert e.value.field == field


def test_a_rerun_says_what_it_replaces_and_leaves_no_stale_plot(tmp_path):
    first = _cli("run", "quickstart", *SMALL, "--out", "o", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert (tmp_path / "o" / "convergence.png").is_file()
    again = _cli("run", "quickstart", *SMALL, "--out", "o", "--no-plots", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "holds an earlier run ('quickstart', 1 episode runs" in " ".join(again.stderr.split())
    assert not (tmp_path / "o" / "convergence.png").exists()
    assert "removed" in again.stdout


def test_a_cell_where_every_pose_collides_warns(tmp_path):
    (tmp_path / "wall.yaml").write_text(
        "name: wall\nepisodes: 1\niterations: 2\ncell:\n  robots: [{id: r0, model: ur5}]\n"
        "  obstacles: [{name: w, center_m: [0, 0, 0.5], size_m: [4, 4, 4]}]\n"
        "calibrators: [{name: lm, kind: lm}]\n"
    )
    proc = _cli("run", "wall.yaml", "--out", "o", "--no-plots", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "robot 'r0' delivered no reading in any episode" in " ".join(proc.stderr.split())


def test_other_commands_check_their_outputs_first(tmp_path):
    (tmp_path / "afile").write_text("x")
    assert "not a folder" in _fail("render", "quickstart", "--out", "afile/x.png", cwd=tmp_path)
    assert "--to" in _fail("scenarios", "--copy", "quickstart", "--to", "afile", cwd=tmp_path)
    assert "--copy" in _fail("scenarios", "--to", "somewhere", cwd=tmp_path)
    assert "--steps" in _fail("bench", "cell", "--robots", "1", "--steps", "0", cwd=tmp_path)
    assert "empty entry" in _fail("bench", "fleet", "--robots", "10,,20", cwd=tmp_path)
    err = _fail("evaluate", "--scenario", "quickstart", "--json", "s.yaml", cwd=tmp_path)
    assert "--json" in err and ".json" in err


def test_int_lists_refuse_empty_entries():
    assert int_list("1,2,4", "--x") == [1, 2, 4]
    with pytest.raises(ConfigError):
        int_list("1,,4", "--x")
    with pytest.raises(ConfigError, match=r"lists \[1\] more than once"):
        int_list("1,2,1", "--robots")  # one row per size


@pytest.mark.parametrize(
    ("line", "field"),
    [
        ("episodes: true", "episodes"),
        ("episodes: '2'", "episodes"),
        ("episodes: 2.0", "episodes"),
        ("output: {dir: 'runs/{nme}'}", "output.dir"),
        ("output: {dir: 'runs/{'}", "output.dir"),
        ("iteration_period_s: '60'", "iteration_period_s"),  # a quoted number
        ("hayati: 'false'", "hayati"),  # a quoted switch: lax mode read it as False
        ("hayati: 1", "hayati"),
        ("effects: {wear: {enabled: 'yes'}}", "effects.wear.enabled"),
    ],
)
def test_scenario_values_that_lax_parsing_would_bend(tmp_path, line, field):
    path = tmp_path / "s.yaml"
    path.write_text(f"name: s\n{line}\ncell:\n  robots: [{{id: r0, model: ur5}}]\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert e.value.field == field


def _scenario(tmp_path: Path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return load_scenario(path).scenario


def test_numbers_written_the_common_way_are_numbers(tmp_path):
    sc = _scenario(
        tmp_path,
        "name: s\niteration_period_s: 6e1\ncell:\n  robots: [{id: r0, model: ur5}]\n"
        "  tracker: {radial_um: 5e0, transverse_um: 1.0e+1}\n",
    )
    assert sc.iteration_period_s == 60.0 and sc.cell.tracker.radial_um == 5.0
    assert sc.cell.tracker.transverse_um == 10.0


def test_exponent_notation_is_a_number_in_number_fields_only(tmp_path):
    sc = _scenario(
        tmp_path,
        "name: s\ncell:\n  robots: [{id: 1e3, model: ur5}]\n  tracker: {radial_um: .5e1}\n"
        "calibrators: [{name: 1e2, kind: lm}]\n",
    )
    assert sc.cell.robots[0].id == "1e3" and sc.calibrators[0].name == "1e2"  # names stay text
    assert sc.cell.tracker.radial_um == 5.0


def _results(tmp_path: Path) -> Path:
    res = api.run("quickstart", episodes=2, iterations=2, calibrators=["lm", "ekf"])
    path = tmp_path / "results.json"
    path.write_text(res.to_json())
    load_results(path)  # the genuine file reads
    return path


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d.update(schema="fleetcal.results/9"), "schema"),
        (lambda d: d.update(episodes=[]), "episodes"),
        (lambda d: d["episodes"][0].update(calibrator="ghost"), "episodes.0.calibrator"),
        (lambda d: d["episodes"][1].update(d["episodes"][0]), "episodes.1"),
        (lambda d: d["episodes"][0]["robots"][0]["trace_mm"].pop(), "episodes.0.robots.0.trace_mm"),
        (
            lambda d: d["episodes"][0]["robots"][0]["trace_mm"].__setitem__(1, None),
            "episodes.0.robots.0.trace_mm",
        ),
        (lambda d: d["episodes"].pop(), "episodes"),  # ekf over one seed, lm over two
        (lambda d: d["episodes"][0].update(robots=[]), "episodes.0.robots"),
        (lambda d: d["episodes"][0]["robots"].append(5), "episodes.0.robots"),
        (lambda d: d["episodes"][0]["robots"][0].pop("crb_mm"), "episodes.0.robots.0.crb_mm"),
        (
            lambda d: d["episodes"][0]["robots"][0].update(iso_ap_mm="x"),
            "episodes.0.robots.0.iso_ap_mm",
        ),
    ],
)
def test_report_refuses_an_edited_results_file(tmp_path, edit, field):
    path = _results(tmp_path)
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError) as e:
        load_results(path)
    assert e.value.field == field


def test_report_names_a_file_that_is_no_text_or_a_folder(tmp_path):
    (tmp_path / "x.png").write_bytes(b"\x89PNG\r\n\xff\xfe")
    err = _fail("report", "x.png", cwd=tmp_path)
    assert "x.png" in err and "not UTF-8" in err
    (tmp_path / "rd" / "results.json").mkdir(parents=True)
    assert "is a folder, not a results file" in _fail("report", "rd", cwd=tmp_path)


def test_a_foreign_line_in_the_suite_records(tmp_path):
    path = tmp_path / "episodes.jsonl"
    path.write_text('{"garbage": 1}\n')
    with pytest.raises(ConfigError) as e:
        read_records(path)
    assert e.value.line == 1 and "episode record" in e.value.message
    path.write_text('{"file": "a", "seed_ind')  # cut short by a stopped run: run again
    assert read_records(path) == {}


def test_telemetry_names_the_keys_reserve_are_refused_before_any_session(tmp_path):
    (tmp_path / "t.yaml").write_text(
        "name: telemetry\nepisodes: 1\niterations: 2\ncell:\n  robots: [{id: r0, model: ur5}]\n"
    )
    err = _fail("run", "t.yaml", "--telemetry", "tcp/127.0.0.1:9", cwd=tmp_path)
    assert "t.yaml:1" in err and "field 'name'" in err and "reserved" in err


def test_a_scenario_path_that_is_no_regular_file():
    with pytest.raises(ConfigError) as e:
        load_scenario("/dev/null")
    assert "not a regular file" in e.value.message


def test_numpy_integers_and_iterators_are_plain_arguments():
    import numpy as np

    res = api.run("quickstart", episodes=np.int64(1), iterations=1, calibrators=iter(["lm"]))
    assert [c["name"] for c in json.loads(res.to_json())["calibrators"]] == ["lm"]
    loaded = load_scenario(
        {"name": "s", "episodes": np.int64(3), "cell": {"robots": [{"id": "r", "model": "ur5"}]}}
    )
    assert loaded.scenario.episodes == 3


def test_a_boolean_inside_a_list_of_numbers_is_refused(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\ncell:\n  robots:\n    - {id: r0, model: ur5, base: {position_m: [true, 0, 0]}}\n"
    )
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert e.value.field.endswith("position_m") and "every item" in e.value.message


def test_a_refused_option_leaves_no_folder_behind(tmp_path):
    _fail("render", "quickstart", "--width", "5", cwd=tmp_path)
    _fail("evaluate", "--suite", str(tmp_path / "nowhere"), cwd=tmp_path)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("site", ["a/b/c", "", "coordinator", "a*b", "s1/"])
def test_a_telemetry_site_that_cannot_name_keys_is_refused_before_the_run(tmp_path, site):
    err = _fail(
        "run", "quickstart", *SMALL, "--telemetry", "tcp/127.0.0.1:17999", "--site", site,
        cwd=tmp_path,
    )  # fmt: skip
    assert "--site" in err and "1-64 of" in err
    assert not (tmp_path / "runs").exists()


def test_a_comparison_of_runs_of_other_lengths_says_so(tmp_path):
    from rich.console import Console

    from fleetcal.experiments.report import comparison_table

    short = api.run("quickstart", episodes=2, iterations=2, calibrators=["lm"]).doc
    longer = api.run("quickstart", episodes=1, iterations=3, calibrators=["lm"]).doc
    console = Console(width=200, record=True)
    console.print(comparison_table([("a", short), ("b", short)]))
    assert "the runs differ" not in console.export_text()
    console.print(comparison_table([("a", short), ("b", longer)]))
    text = " ".join(console.export_text().split())
    assert "the runs differ: a 2 iterations x 2 episodes, b 3 iterations x 1 episodes" in text


def test_a_comparison_names_a_row_that_is_another_calibrator_in_one_run():
    import copy

    from rich.console import Console

    from fleetcal.experiments.report import comparison_table

    doc = api.run("quickstart", episodes=1, iterations=2, calibrators=["lm"]).doc
    other = copy.deepcopy(doc)
    other["calibrators"][0]["options"] = {"window": 5}
    console = Console(width=200, record=True)
    console.print(comparison_table([("a", doc), ("b", doc)]))
    assert "not the same calibrator" not in console.export_text()
    console.print(comparison_table([("a", doc), ("b", other)]))
    text = " ".join(console.export_text().split())
    assert "row(s) ['lm'] are not the same calibrator in every run" in text
