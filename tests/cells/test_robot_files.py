"""Robot files: built-ins load with their sources, a user file works by path, bad files fail
with the file and the field named."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.robot import load_robot, load_robot_file

EXAMPLE = Path(__file__).resolve().parents[2] / "scenarios" / "robots" / "example_arm.yaml"


@pytest.mark.parametrize("name", ["ur5", "irb120"])
def test_builtin_robots_carry_their_source(name):
    rb = load_robot(name)
    assert rb.name == name
    assert len(rb.source) > 20
    assert rb.a.shape == (6,)


def test_ur5_table_matches_reference():
    rb = load_robot("ur5")
    np.testing.assert_allclose(rb.d, [0.089159, 0, 0, 0.10915, 0.09465, 0.0823])
    np.testing.assert_allclose(rb.a, [0, -0.425, -0.39225, 0, 0, 0])
    assert rb.parallel_joints == (1, 2)


def test_irb120_parallel_pair():
    assert load_robot("irb120").parallel_joints == (1,)


def test_user_robot_file_by_path():
    rb = load_robot(str(EXAMPLE))
    assert rb.name == "example_arm"


def _broken(tmp_path, old, new):
    text = EXAMPLE.read_text().replace(old, new)
    p = tmp_path / "bad_arm.yaml"
    p.write_text(text)
    return p


def test_missing_field_names_file_and_field(tmp_path):
    p = _broken(tmp_path, "rated_payload_kg: 6.0\n", "")
    with pytest.raises(ConfigError) as e:
        load_robot_file(p)
    assert "bad_arm.yaml" in str(e.value) and "rated_payload_kg" in str(e.value)


def test_wrong_count_names_field_and_line(tmp_path):
    p = _broken(
        tmp_path,
        "link_radii_m: [0.07, 0.06, 0.05, 0.045, 0.04, 0.03]",
        "link_radii_m: [0.07, 0.06]",
    )
    with pytest.raises(ConfigError) as e:
        load_robot_file(p)
    assert e.value.field == "link_radii_m"
    assert e.value.line is not None
    assert "6 values" in e.value.message


def test_bad_joint_sign(tmp_path):
    p = _broken(
        tmp_path,
        "offset_deg: 0,   sign: 1, limits_deg: [-170, 170]",
        "offset_deg: 0,   sign: 2, limits_deg: [-170, 170]",
    )
    with pytest.raises(ConfigError) as e:
        load_robot_file(p)
    assert e.value.field.startswith("joints.0.sign")


def test_missing_robot_file():
    with pytest.raises(ConfigError) as e:
        load_robot("no/such/arm.yaml")
    assert "not found" in str(e.value)
