"""`fleetcal factory` options checked before any scheduler runs, and empty path options
refused by every command (Path("") would be the current folder)."""

import subprocess
import sys
from pathlib import Path

import pytest

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _run(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=120, cwd=cwd)


def _one_line_error(proc: subprocess.CompletedProcess) -> str:
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "Traceback" not in out, out
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("schedulers", "says"),
    [
        ("", "empty: name at least one scheduler"),
        (",", "empty: name at least one scheduler"),
        ("periodic,periodic", "names ['periodic'] more than once"),
        ("periodic,nope", "unknown ['nope']"),
    ],
)
def test_factory_schedulers_are_checked_first(tmp_path, schedulers, says):
    proc = _run("factory", "fleet_factory", "--schedulers", schedulers, "--out", "o", cwd=tmp_path)
    line = _one_line_error(proc)
    assert "--schedulers" in line and says in line, line
    assert not (tmp_path / "o").exists()  # refused before the output folder is made


def test_factory_out_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("")
    proc = _run("factory", "fleet_factory", "--iterations", "1", "--out", "afile", cwd=tmp_path)
    line = _one_line_error(proc)
    assert "afile" in line and "--out" in line and "is a file, not a folder" in line, line


@pytest.mark.parametrize(
    "argv",
    [
        ("run", "quickstart", "--out", ""),
        ("factory", "fleet_factory", "--out", " "),
        ("train", "--log-dir", ""),
        ("report", ""),
    ],
)
def test_an_empty_path_option_is_refused(tmp_path, argv):
    proc = _run(*argv, cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "an empty path" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not any(tmp_path.iterdir())  # nothing written into the current folder


TINY = """name: tiny
episodes: 1
iterations: 3
cell:
  robots:
    - {id: r0, model: ur5}
calibrators:
  - {name: lm, kind: lm}
"""


def test_a_folder_named_like_an_output_file_is_found_before_the_work(tmp_path):
    (tmp_path / "s.yaml").write_text(TINY)
    assert _run("run", "s.yaml", "--out", "out", cwd=tmp_path).returncode == 0
    (tmp_path / "out" / "convergence.png").unlink()
    (tmp_path / "out" / "convergence.png").mkdir()
    line = _one_line_error(_run("report", "out", cwd=tmp_path))
    assert "out/convergence.png: field 'dirs' is a folder where this writes" in line, line
    line = _one_line_error(_run("run", "s.yaml", "--out", "out", cwd=tmp_path))
    assert "--out: out/convergence.png: is a folder" in line, line
    (tmp_path / "fresh" / "results.json").mkdir(parents=True)
    proc = _run("run", "s.yaml", "--out", "fresh", "--no-plots", cwd=tmp_path)
    assert "--out: fresh/results.json: is a folder" in _one_line_error(proc)
    assert not (tmp_path / "fresh" / "episodes.partial.jsonl").exists()  # no episode ran


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("factory", "fleet_factory", "--settings", "."), "--settings: .: is a folder"),
        (("train-bank", "--regimes", ".", "--out", "b.pt"), "--regimes: .: is a folder"),
    ],
)
def test_a_folder_given_as_an_input_file_says_so(tmp_path, argv, says):
    line = _one_line_error(_run(*argv, cwd=tmp_path))
    assert says in line, line


def test_each_scenario_compares_into_a_folder_of_its_own():
    from fleetcal.cli.factory import default_out

    assert default_out("scenarios/fleet_factory.yaml") == Path("runs/fleet_factory")
    assert default_out("/x/quickstart.yaml") == Path("runs/quickstart_factory")


def test_a_rerun_with_fewer_schedulers_names_the_folders_it_leaves(tmp_path):
    from types import SimpleNamespace

    from fleetcal.cli.factory import _left_from_earlier

    settings = SimpleNamespace(schedulers={"threshold": 1, "periodic": 2, "drift_aware": 3})
    for name in ("threshold", "periodic", "notes"):
        (tmp_path / name).mkdir()
    said = _left_from_earlier(tmp_path, settings, ["threshold"])
    assert said == "; periodic/ (of schedulers this run leaves out) stay, outside its results"
    assert _left_from_earlier(tmp_path, settings, ["threshold", "periodic"]) == ""
