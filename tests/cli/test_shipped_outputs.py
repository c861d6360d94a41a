"""Training outputs never land in the shipped checkpoints, and a replaced file is named."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cli.shipped_outputs import not_shipped, shipped_folder, warn_replaced


def test_the_shipped_folder_and_anything_under_it_are_refused(tmp_path):
    for path in (shipped_folder(), shipped_folder() / "bank_selector.pt", shipped_folder() / "a/b"):
        with pytest.raises(ConfigError, match="shipped checkpoints"):
            not_shipped(path, "--out")
    assert not_shipped(tmp_path / "mine.pt", "--out") == tmp_path / "mine.pt"
    assert not_shipped(None, "--out") is None


def test_a_replaced_file_is_named_and_a_new_one_is_not(tmp_path, capsys):
    warn_replaced(tmp_path / "new.json")
    assert capsys.readouterr().err == ""
    (tmp_path / "old.json").write_text("{}")
    warn_replaced(tmp_path / "old.json", "this evaluation replaces it")
    assert (
        capsys.readouterr().err
        == f"warning: {tmp_path / 'old.json'} exists; this evaluation replaces it\n"
    )


def test_the_closing_line_says_when_no_episode_finished():
    from fleetcal.cli.train import _final_return

    assert _final_return(float("nan")).startswith("no episode finished")
    assert _final_return(-1.23456) == "final mean episode return -1.235"
