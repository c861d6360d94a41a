"""`max_effort_nm` in a robot file is rejected with a message naming file, line and field:
the twin never limits joint torque, so a value there would silently mean nothing."""

from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.robot import load_robot_file

EXAMPLE = Path(__file__).resolve().parents[2] / "scenarios" / "robots" / "example_arm.yaml"


def test_max_effort_is_rejected_with_file_line_and_field(tmp_path):
    text = EXAMPLE.read_text()
    assert "max_effort_nm" not in text
    bad = tmp_path / "arm.yaml"
    bad.write_text(text.rstrip("\n") + "\nmax_effort_nm: [150, 150, 150, 28, 28, 28]\n")
    with pytest.raises(ConfigError) as exc:
        load_robot_file(bad)
    msg = exc.value.describe()
    line = len(bad.read_text().splitlines())
    assert f"arm.yaml:{line}" in msg and "'max_effort_nm'" in msg and "remove the key" in msg


def test_shipped_robot_files_load():
    from fleetcal.cells.robot import BUILTIN_ROBOTS, load_robot

    assert [load_robot(r).name for r in BUILTIN_ROBOTS] == list(BUILTIN_ROBOTS)
