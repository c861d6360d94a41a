"""A misspelt required key (`nam:` for `name:`) is reported as the unknown key it is, with its
line, and says which required field it probably meant; not as a missing field without a line."""

from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario


@pytest.mark.parametrize(
    ("text", "line", "key", "meant"),
    [
        ("nam: x\ncell:\n  robots: [{id: r0}]\n", 1, "nam", "name"),
        ("name: x\ncelll:\n  robots: [{id: r0}]\n", 2, "celll", "cell"),
        ("name: x\ncell:\n  robot: [{id: r0}]\n", 3, "cell.robot", "robots"),
    ],
)
def test_a_misspelt_required_key_names_its_line_and_the_field_it_meant(
    tmp_path: Path, text: str, line: int, key: str, meant: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    message = exc.value.describe()
    assert f"s.yaml:{line}: field '{key}' unknown key" in message
    assert f"the required field '{meant}' is missing" in message


def test_a_missing_field_alone_is_still_said_so(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("cell:\n  robots: [{id: r0}]\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "field 'name' required field is missing" in exc.value.describe()


def test_an_unknown_key_unlike_the_missing_field_is_not_called_its_misspelling(
    tmp_path: Path,
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("descripton: x\ncell:\n  robots: [{id: r0}]\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    assert "field 'name' required field is missing" in exc.value.describe()
