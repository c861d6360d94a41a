"""Values a scenario must hold together or a command line must be able to pick: the thermal
time constants in order, calibrator names without commas, slashes or padding."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario

SCENARIO = """name: vtest
episodes: 1
iterations: 3
cell:
  robots:
    - {{id: r0, model: ur5}}
calibrators:
  - {{name: {name}, kind: lm}}
{extra}"""


def _load(tmp_path, name="lm", extra=""):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(name=name, extra=extra))
    return load_scenario(path)


def test_thermal_time_constants_out_of_order_are_one_line(tmp_path):
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, extra="effects:\n  thermal: {tau_min_s: 3600, tau_max_s: 100}\n")
    assert "field 'effects.thermal' tau_max_s must be >= tau_min_s" in str(exc.value)
    equal = "effects:\n  thermal: {tau_min_s: 600, tau_max_s: 600}\n"
    assert _load(tmp_path, extra=equal).scenario.effects.thermal.tau_max_s == 600


@pytest.mark.parametrize(
    ("name", "says"),
    [
        ('""', "not empty"),
        ('" lm"', "without leading or trailing space"),
        ('"a,b"', "has no ','"),
        ('"../../x"', "has no '/'"),
    ],
)
def test_calibrator_names_that_cannot_be_picked_are_refused(tmp_path, name, says):
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, name=name)
    text = str(exc.value)
    assert "s.yaml:8: field 'calibrators.0.name'" in text and says in text, text


def test_grid_style_names_stay_allowed(tmp_path):
    loaded = _load(tmp_path, name='"lm[window 5]"')
    assert loaded.scenario.calibrators[0].name == "lm[window 5]"


def test_a_folder_as_robot_model_names_the_scenario_field(tmp_path):
    (tmp_path / "arms").mkdir()
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(name="lm", extra="").replace("model: ur5", "model: arms"))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    said = str(exc.value)
    assert said.startswith(f"{path}:6: field 'cell.robots.0.model' robot file expected"), said
    assert "this is a folder" in said


@pytest.mark.parametrize(("old", "new"), [("id: r0", "id: 5"), ("name: vtest", "name: yes")])
def test_an_unquoted_number_or_switch_where_text_belongs_says_to_quote_it(tmp_path, old, new):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(name="lm", extra="").replace(old, new))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "valid string" in str(exc.value) and "quote it to make it text" in str(exc.value)


def test_more_poses_an_iteration_than_the_program_has_is_refused(tmp_path):
    extra = "poses: {program: grid, count: 27, per_iteration: 40}\n"
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, extra=extra)
    said = str(exc.value)
    assert "s.yaml:9: field 'poses.per_iteration' 40 is more than the program's 27" in said, said
    trajectory = "poses: {program: trajectory, count: 6, per_iteration: 8}\n"
    assert _load(tmp_path, extra=trajectory).scenario.poses.per_iteration == 8


def test_a_dict_scenario_says_where_a_relative_robot_file_was_looked_for(tmp_path, monkeypatch):
    import yaml

    monkeypatch.chdir(tmp_path)
    data = yaml.safe_load(SCENARIO.format(name="lm", extra="").replace("ur5", "arms/arm.yaml"))
    with pytest.raises(ConfigError) as exc:
        load_scenario(data)
    said = str(exc.value)
    assert "field 'cell.robots.0.model' robot file not found" in said
    assert "relative paths are the working directory's" in said, said


@pytest.mark.parametrize(
    ("extra", "field", "says"),
    [
        (
            "disturbances:\n  - {type: thermal_ramp, start: 1, delta_K: 5, robots: [r0]}\n",
            "disturbances.0.robots",
            "a thermal_ramp changes the cell's air temperature, which every arm shares",
        ),
        (
            "poses: {program: grid, count: 27, per_iteration: 4, cycle_payload_kg: 2}\n",
            "poses.cycle_payload_kg",
            "applies to the trajectory program only",
        ),
        (
            "poses: {program: static, count: 4, per_iteration: 4, speed_scale: 0.5}\n",
            "poses.speed_scale",
            "applies to the trajectory program only",
        ),
        (
            "effects:\n  compliance: {enabled: false}\n  hardening: {scale: 0.5}\n",
            "effects.hardening",
            "needs compliance.enabled",
        ),
        (
            "effects:\n  thermal: {enabled: false}\n  gradient: {spread: 0.2}\n",
            "effects.gradient",
            "needs thermal.enabled",
        ),
    ],
)
def test_keys_that_would_be_silently_ignored_are_refused(tmp_path, extra, field, says):
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, extra=extra)
    text = str(exc.value)
    assert f"field '{field}'" in text and says in text, text


def test_what_the_ignored_keys_mean_stays_allowed(tmp_path):
    ok = [
        "disturbances:\n  - {type: thermal_ramp, start: 1, delta_K: 5, robots: all}\n",
        "poses: {program: trajectory, count: 10, per_iteration: 4, cycle_payload_kg: 2}\n",
        "effects:\n  compliance: {enabled: false}\n  hardening: {enabled: false}\n",
        "effects:\n  compliance: {enabled: false}\n",  # hardening left at its default
    ]
    for extra in ok:
        _load(tmp_path, extra=extra)


def test_an_unreachable_validation_box_names_its_own_field(tmp_path):
    from fleetcal.cells.cell_sim import CellSimulation
    from fleetcal.cells.errors import UnbuildableWorldError

    loaded = _load(tmp_path, extra="validation: {count: 20, region_scale: 0.01}\n")
    with pytest.raises(UnbuildableWorldError) as exc:
        CellSimulation(loaded, 0)
    text = str(exc.value)
    assert "s.yaml:9: field 'validation.region_scale' robot 'r0': 20 validation poses" in text, text


def test_a_short_list_says_so(tmp_path):
    path = tmp_path / "s.yaml"
    text = SCENARIO.format(name="lm", extra="").replace(
        "{id: r0, model: ur5}", "{id: r0, model: ur5, base: {position_m: [0, 0]}}"
    )
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "field 'cell.robots.0.base.position_m' has too few values: item 3 is missing" in str(
        exc.value
    )


def test_an_unreachable_robot_file_workspace_names_the_robot_file(tmp_path):
    from pathlib import Path

    from fleetcal.cells.cell_sim import CellSimulation
    from fleetcal.cells.errors import UnbuildableWorldError

    arm = (Path(__file__).resolve().parents[2] / "scenarios/robots/example_arm.yaml").read_text()
    far = arm.replace("center_m: [0.5, 0.0, 0.4]", "center_m: [3.0, 0.0, 0.0]")
    assert far != arm
    (tmp_path / "far_arm.yaml").write_text(far)
    path = tmp_path / "s.yaml"
    path.write_text(
        SCENARIO.format(name="lm", extra="").replace("model: ur5", "model: far_arm.yaml")
    )
    with pytest.raises(UnbuildableWorldError) as exc:
        CellSimulation(load_scenario(path), 0)
    assert "the workspace box of its robot file, far_arm.yaml" in str(exc.value)


def test_more_validation_poses_than_the_box_holds_names_the_count(tmp_path):
    from fleetcal.cells.cell_sim import CellSimulation
    from fleetcal.cells.errors import UnbuildableWorldError

    small = "region: {center_m: [0.4, 0, 0.3], size_m: [0.1, 0.1, 0.1]}"
    extra = f"poses: {{program: static, count: 8, per_iteration: 4, {small}}}\n"
    loaded = _load(tmp_path, extra=extra + "validation: {count: 30}\n")
    with pytest.raises(UnbuildableWorldError) as exc:
        CellSimulation(loaded, 0)
    assert "field 'validation.count' robot 'r0': 30 validation poses" in str(exc.value)


def test_a_scenario_name_too_long_for_a_folder_is_refused_by_field(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(name="lm", extra="").replace("vtest", "a" * 129))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "s.yaml:1: field 'name' String should have at most 128 characters" in str(exc.value)
    path.write_text(SCENARIO.format(name="lm", extra="").replace("vtest", "a" * 128))
    assert load_scenario(path).scenario.name == "a" * 128
