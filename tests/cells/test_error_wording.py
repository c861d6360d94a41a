"""How a ConfigError reads: a file's field, an option alone, and an option's file."""

from fleetcal.cells.errors import ConfigError


def test_a_files_field_an_option_and_an_options_file():
    assert str(ConfigError("cell.yaml", "robots[0].base", "expected 3 numbers", line=4)) == (
        "cell.yaml:4: field 'robots[0].base' expected 3 numbers"
    )
    assert str(ConfigError(None, "--fps", "must be in (0, 60]")) == "--fps: must be in (0, 60]"
    assert str(ConfigError("out/f.txt", "--out", "is a file, not a folder")) == (
        "--out out/f.txt: is a file, not a folder"
    )
