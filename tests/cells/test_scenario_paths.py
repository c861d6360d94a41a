"""Files a scenario names by a relative path are looked up beside the scenario file, so a
scenario folder can be moved and run from anywhere."""

import os
from pathlib import Path

from fleetcal.cells.scenario_loader import load_scenario

TEXT = """name: paths
iterations: 2
cell:
  robots:
    - {id: r0, model: ur5}
calibrators:
  - {name: rl, kind: rl, options: {checkpoint: policy.pt}}
  - {name: lm, kind: lm}
"""


def _checkpoint(loaded) -> str:
    return loaded.scenario.calibrators[0].options["checkpoint"]


def test_checkpoint_beside_the_scenario(tmp_path, monkeypatch):
    folder = tmp_path / "cell"
    folder.mkdir()
    (folder / "policy.pt").write_bytes(b"")
    (folder / "s.yaml").write_text(TEXT)
    monkeypatch.chdir(tmp_path)
    loaded = load_scenario(folder / "s.yaml")
    assert Path(_checkpoint(loaded)) == folder / "policy.pt"
    assert loaded.scenario.calibrators[1].options == {}


def test_checkpoint_only_in_the_working_directory_still_works(tmp_path, monkeypatch):
    folder = tmp_path / "cell"
    folder.mkdir()
    (folder / "s.yaml").write_text(TEXT)
    (tmp_path / "policy.pt").write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    assert _checkpoint(load_scenario(folder / "s.yaml")) == "policy.pt"
    assert os.path.isfile(_checkpoint(load_scenario(folder / "s.yaml")))


def test_a_dict_scenario_keeps_its_paths(tmp_path, monkeypatch):
    import yaml

    monkeypatch.chdir(tmp_path)
    assert _checkpoint(load_scenario(yaml.safe_load(TEXT))) == "policy.pt"
