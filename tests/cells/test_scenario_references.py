"""References inside a scenario: a disturbance's `robots` is 'all' or a list of ids, and a
calibrator name is used once. Errors name the field as the file has it (the later entry of a
repeated name; no pydantic names of a union's members, `list[str]`, `literal['all']`)."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario

SCENARIO = """name: dtest
episodes: 1
iterations: 3
cell:
  robots:
    - {{id: r0, model: ur5}}
poses: {{program: grid, count: 27, per_iteration: 4}}
validation: {{count: 5}}
disturbances:
  - {{type: joint_fault, start: 1, robots: {robots}}}
"""


@pytest.mark.parametrize(
    ("robots", "field", "says"),
    [
        ("[]", "'disturbances.0.robots'", "an empty list hits no robot"),
        ("r0", "'disturbances.0.robots'", "expected 'all' or a list of robot ids such as [r0]"),
        ("[1]", "'disturbances.0.robots.0'", "valid string"),
        ("5", "'disturbances.0.robots'", "valid list"),
    ],
)
def test_bad_robots_name_the_field(tmp_path, robots, field, says):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(robots=robots))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert f"s.yaml:10: field {field}" in text and says in text, text
    assert "list[str]" not in text and "literal" not in text


@pytest.mark.parametrize("robots", ["all", "[r0]"])
def test_all_or_a_list_of_ids_loads(tmp_path, robots):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(robots=robots))
    d = load_scenario(path).scenario.disturbances[0]
    assert d.robots == ("all" if robots == "all" else ["r0"])


def test_a_repeated_calibrator_name_names_the_later_entry(tmp_path):
    path = tmp_path / "s.yaml"
    text = SCENARIO.format(robots="all") + (
        "calibrators:\n  - {name: lm, kind: lm}\n  - {name: bank, kind: mhe_bank}\n"
        "  - {name: lm, kind: lm_elastic}\n"
    )
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert "s.yaml:14: field 'calibrators.2.name' 'lm' already names calibrators.0" in text, text


@pytest.mark.parametrize("value", ["y" * 200, "[" + ", ".join(["1"] * 150) + "]"])
def test_a_long_bad_value_is_echoed_cut(tmp_path, value):
    path = tmp_path / "s.yaml"
    path.write_text(
        SCENARIO.format(robots="all").replace("episodes: 1", f"episodes: 1\nseed: {value}")
    )
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert "field 'seed' expected an integer" in text and "chars)" in text
    assert len(text) < 250, text


def test_a_built_in_model_in_other_case_is_suggested(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(robots="all").replace("model: ur5", "model: UR5"))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert "s.yaml:6: field 'cell.robots.0.model'" in text and "did you mean 'ur5'?" in text


def test_a_long_repeated_name_or_bare_id_is_echoed_cut(tmp_path):
    path = tmp_path / "s.yaml"
    long = "n" * 300
    rows = f"calibrators:\n  - {{name: {long}, kind: lm}}\n  - {{name: {long}, kind: ekf}}\n"
    for text in (SCENARIO.format(robots="all") + rows, SCENARIO.format(robots=long)):
        path.write_text(text)
        with pytest.raises(ConfigError) as exc:
            load_scenario(path)
        said = str(exc.value).removeprefix(str(path))
        assert "chars)" in said and len(said) < 250, said
