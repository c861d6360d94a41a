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


@pytest.mark.parametrize(
    ("old", "new", "field", "says"),
    [
        (
            "alpha_deg: -90, d_m: 0.33",
            "alpha_deg: -1.5708, d_m: 0.33",
            "joints.0.alpha_deg",
            "radians",
        ),
        ("limits_deg: [-170, 170]", "limits_deg: [-2.97, 2.97]", "joints.0.limits_deg", "radians"),
        ("repeatability_mm: 0.03", "repeatability_mm: 0.00003", "repeatability_mm", "0.001"),
        (
            "sign: 1, limits_deg: [-170, 170]",
            "sign: true, limits_deg: [-170, 170]",
            "joints.0.sign",
            "integer",
        ),
        ("name: example_arm", "name: ''", "name", "at least 1"),
    ],
)
def test_unit_slips_are_refused(tmp_path, old, new, field, says):
    assert old in EXAMPLE.read_text()
    with pytest.raises(ConfigError) as e:
        load_robot_file(_broken(tmp_path, old, new))
    assert e.value.field == field and says in e.value.message


def test_limits_in_radians_on_every_joint_are_refused(tmp_path):
    text = EXAMPLE.read_text()
    for lim in ("[-170, 170]", "[-120, 120]", "[-150, 80]", "[-180, 180]", "[-360, 360]"):
        text = text.replace(f"limits_deg: {lim}", "limits_deg: [-6.2832, 6.2832]")
    p = tmp_path / "rad_limits.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_robot_file(p)
    assert e.value.field == "joints" and "look like radians" in e.value.message


def test_a_stiffness_of_one_is_refused(tmp_path):
    text = EXAMPLE.read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("joint_stiffness_nm_per_rad"))
    p = _broken(tmp_path, line, "joint_stiffness_nm_per_rad: [1, 1, 1, 1, 1, 1]")
    with pytest.raises(ConfigError) as e:
        load_robot_file(p)
    assert e.value.field == "joint_stiffness_nm_per_rad" and "[100, 1e+10]" in e.value.message


def test_a_relative_robot_path_is_the_scenario_folders_first(tmp_path, monkeypatch):
    (tmp_path / "cell").mkdir()
    (tmp_path / "cwd").mkdir()
    (tmp_path / "cell" / "arm.yaml").write_text(EXAMPLE.read_text())
    other = EXAMPLE.read_text().replace("name: example_arm", "name: wrong_arm_from_cwd")
    (tmp_path / "cwd" / "arm.yaml").write_text(other)
    monkeypatch.chdir(tmp_path / "cwd")
    assert load_robot("arm.yaml", tmp_path / "cell").name == "example_arm"
    assert load_robot("arm.yaml", tmp_path / "elsewhere").name == "wrong_arm_from_cwd"


@pytest.mark.parametrize(
    ("a6", "alpha6_deg", "tool", "says"),
    [
        (0.0, 0.0, (0.03, 0.02, 0.05), None),
        (0.0, 0.0, (0.0, 0.0, 0.05), "lies on the flange axis"),
        (0.04, 0.0, (0.0, 0.0, 0.05), None),  # a6 carries the point off joint 6's axis
        (0.04, 0.0, (-0.04, 0.0, 0.05), "lies on the flange axis"),
        (0.0, 90.0, (0.0, 0.0, 0.05), None),  # alpha6 turns the flange's z off the axis
        (0.0, 90.0, (0.0, 0.05, 0.0), "lies on the flange axis"),
        (0.0, 0.0, (0.004, 0.0, 0.05), "4.0 mm from the flange axis"),
    ],
)
def test_the_tool_point_warning_measures_the_lever_about_joint_6(a6, alpha6_deg, tool, says):
    import dataclasses

    from fleetcal.cells.robot import tool_point_warning

    ur5 = load_robot("ur5")
    robot = dataclasses.replace(
        ur5,
        a=np.r_[ur5.a[:5], a6],
        alpha=np.r_[ur5.alpha[:5], np.deg2rad(alpha6_deg)],
        tool_point=np.array(tool),
    )
    why = tool_point_warning(robot)
    assert (why is None) if says is None else (why is not None and says in why), why
