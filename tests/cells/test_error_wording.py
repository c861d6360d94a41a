"""How a ConfigError reads: a file's field, an option alone, and an option's file."""

from fleetcal.cells.errors import ConfigError


def test_a_files_field_an_option_and_an_options_file():
    assert str(ConfigError("cell.yaml", "robots[0].base", "expected 3 numbers", line=4)) == (
        "cell.yaml:4: field 'robots[0].base' expected 3 numbers"
    )
    assert str(ConfigError(None, "--fps", "must be in (0, 60]")) == "--fps: must be in (0, 60]"
    assert str(ConfigError("out/f.txt", "--out", "is a file, not a folder")) == (
        "--out: out/f.txt: is a file, not a folder"
    )


def test_a_long_value_is_cut_before_it_is_quoted():
    from fleetcal.cells.errors import MAX_ECHO, echo

    said = echo("r" * 100)
    assert said == "'" + "r" * (MAX_ECHO - 2) + "'...(+22 chars)"
    assert echo("\x00" * 100).startswith("'\\x00") and "'...(+" in echo("\x00" * 100)
    assert echo("ok") == "'ok'" and echo(12) == "12"
