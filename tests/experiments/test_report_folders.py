"""`fleetcal report` on a folder without results.json says what the folder holds instead."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.experiments.report import load_results


def _why(folder) -> str:
    with pytest.raises(ConfigError) as exc:
        load_results(folder)
    return str(exc.value)


def test_a_suite_folder_points_to_its_table(tmp_path):
    (tmp_path / "suite.json").write_text("{}")
    assert "holds a suite's suite.json: its table is suite.md beside it" in _why(tmp_path)


def test_a_stopped_run_points_to_resume(tmp_path):
    (tmp_path / "episodes.partial.jsonl").write_text("")
    assert "finish it with `fleetcal run ... --resume` and the same --out" in _why(tmp_path)


def test_an_empty_folder_points_to_run(tmp_path):
    assert _why(tmp_path).endswith("no results.json here (run `fleetcal run` first)")


def test_a_folder_that_does_not_exist_is_said_so(tmp_path):
    assert _why(tmp_path / "nothere").endswith(
        "nothere: no such folder or file (give a run's --out folder)"
    )
