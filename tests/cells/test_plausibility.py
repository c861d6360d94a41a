"""Valid but implausible physics is warned of before a run, naming the key; the shipped
scenarios and arms warn of nothing."""

from pathlib import Path

import pytest

from fleetcal.cells.plausibility import joint2_sag_mm, plausibility_warnings
from fleetcal.cells.robot import load_robot_file
from fleetcal.cells.scenario_loader import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = """name: ptest
episodes: 1
iterations: 3
cell:
  robots:
    - {{id: r0, model: {model}}}
{extra}"""


def _warnings(tmp_path, extra="", model="ur5"):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(extra=extra, model=model))
    return plausibility_warnings(load_scenario(path))


def test_the_shipped_scenarios_warn_of_nothing():
    files = [f for f in sorted((ROOT / "scenarios").rglob("*.yaml")) if "robots" not in f.parts]
    assert len(files) > 20
    for f in files:
        assert plausibility_warnings(load_scenario(f)) == [], f


@pytest.mark.parametrize(
    ("effects", "names"),
    [
        ("bending: {youngs_modulus_GPa: 0.001}", "effects.bending.youngs_modulus_GPa 0.001"),
        ("bending: {wall_mm: 500}", "effects.bending.wall_mm 500"),
        ("transmission: {accuracy_arcmin: 600}", "effects.transmission.accuracy_arcmin 600"),
        ("wear: {offset_deg_per_sqrt_h: 100}", "effects.wear.offset_deg_per_sqrt_h 100"),
        ("registration: {drift_um_per_sqrt_h: 1e6}", "effects.registration.drift_um_per_sqrt_h"),
    ],
)
def test_each_implausible_effect_is_named(tmp_path, effects, names):
    (line,) = _warnings(tmp_path, extra=f"effects:\n  {effects}\n")
    assert line.startswith(names), line


def test_a_switched_off_effect_is_not_judged(tmp_path):
    extra = "effects:\n  bending: {enabled: false, youngs_modulus_GPa: 0.001}\n"
    assert _warnings(tmp_path, extra=extra) == []


def test_an_arm_that_sags_by_centimetres_is_named(tmp_path):
    text = (ROOT / "scenarios/robots/example_arm.yaml").read_text()
    soft = text.replace("nm_per_rad: [1.5e5, 1.5e5,", "nm_per_rad: [1.5e5, 100.0,")
    assert soft != text
    arm = tmp_path / "soft_arm.yaml"
    arm.write_text(soft)
    assert 700 < joint2_sag_mm(load_robot_file(arm)) < 800
    (line,) = _warnings(tmp_path, model="soft_arm.yaml")
    assert "robot 'r0' (soft_arm.yaml)" in line and "sag by about 770 mm" in line, line


@pytest.mark.parametrize(
    ("position", "says"),
    [
        ("[0, 0, 0]", "lies 0.00 m from the base of robot 'r0', in the arm"),
        (
            "[0.45, 0, 0.3]",
            "lies inside the measurement box of robot 'r0': the arm would strike it",
        ),
    ],
)
def test_a_tracker_inside_an_arm_is_named(tmp_path, position, says):
    (line,) = _warnings(tmp_path, extra=f"  tracker: {{position_m: {position}}}\n")
    assert line.startswith("cell.tracker.position_m [") and says in line, line
