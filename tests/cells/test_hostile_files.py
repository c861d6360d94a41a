"""Scenario and robot files from an attack run: each is a one-line ConfigError (exit 2 in the
CLI), never a traceback, a hang or gigabytes of memory."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.robot import load_robot, load_robot_file
from fleetcal.cells.scenario_loader import load_scenario, scenario_from_text
from fleetcal.policies.registry import make_calibrator

ROOT = Path(__file__).resolve().parents[2]
QUICK = (ROOT / "scenarios" / "quickstart.yaml").read_text()
UR5 = (ROOT / "fleetcal" / "cells" / "robots" / "ur5.yaml").read_text()

BOMB = "lol0: &a0 [lol, lol]\n" + "".join(
    f"lol{n}: &a{n} [{', '.join([f'*a{n - 1}'] * 9)}]\n" for n in range(1, 9)
)


def refused(text: str, path: Path | None = None) -> ConfigError:
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        scenario_from_text(text, path)
    # Refused before expansion: the unguarded loader took minutes and gigabytes on these.
    assert time.perf_counter() - t0 < 30.0
    assert len(str(err.value)) < 1000
    return err.value


def test_alias_bomb_is_refused_at_once():
    assert "aliases" in refused(BOMB).message
    assert "aliases" in refused(QUICK + "\nx: &a [1]\ny: *a\n").message


@pytest.mark.parametrize("depth", [65, 500, 5000])
def test_deep_nesting_is_refused(depth):
    assert "nesting" in refused("a: " + "[" * depth + "]" * depth + "\n").message


def test_huge_integer_is_refused():
    err = refused(QUICK.replace("seed: 7", "seed: " + "9" * 5000))
    line = QUICK.splitlines().index("seed: 7") + 1
    assert "digits" in err.message and err.line == line


def test_non_utf8_and_huge_files(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(QUICK.encode() + b"\n# \xff\xfe\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_scenario(bad)
    big = tmp_path / "big.yaml"
    big.write_text(QUICK + "#" * (2 << 20))
    with pytest.raises(ConfigError, match="larger than"):
        load_scenario(big)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("count: 64", "count: 64, region_scale: .inf", "poses"),
        ("program: grid", "program: " + "g" * 1_000_000, "poses.program"),
        ("model: ur5", "model: " + "a" * 1000, "cell.robots.0.model"),
        ("validation: {count: 20}", "validation: {count: 20}\nseed: .nan", "seed"),
    ],
)
def test_unbounded_values_are_refused_with_a_short_message(old, new, field):
    err = refused(QUICK.replace(old, new, 1))
    assert err.field.startswith(field.split(".")[0])


@pytest.mark.parametrize(
    "extra",
    [
        "disturbances: [{type: vibration, start: 1, amplitude_um: 1e308}]",
        "disturbances: [{type: burst, start: 1, noise_factor: .inf}]",
        "cell: {robots: [{id: r0}], tracker: {growth_um_per_m: .inf}}",
        "cell: {robots: [{id: r0, payload_kg: 1e300}]}",
        "cell: {robots: [{id: r0, base: {position_m: [1e300, 0, 0]}}]}",
    ],
)
def test_infinite_or_absurd_physics_is_refused(extra):
    text = QUICK.replace("cell:\n  robots:\n    - {id: r0, model: ur5}\n", "")
    refused(text + extra + "\n")


def test_model_path_too_long_is_a_config_error():
    with pytest.raises(ConfigError, match="unusable robot file path"):
        load_robot("x" * 5000)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("link_radii_m: [", "link_radii_m: [1.0e-320, "),
        ("repeatability_mm:", "repeatability_mm: .inf\nx_repeat:"),
        ("rated_payload_kg:", "rated_payload_kg: 1e308\nx_payload:"),
    ],
)
def test_robot_file_bounds(tmp_path, old, new):
    assert old in UR5
    text = UR5.replace(old, new, 1)
    p = tmp_path / "arm.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError):
        load_robot_file(p)


@pytest.mark.parametrize(
    ("kind", "options"),
    [
        ("lm", {"max_nfev": [[]]}),
        ("lm", {"window": 1e29}),
        ("lm", {"robust_scale_um": [1, 2, 3]}),
        ("lm", {"max_nfev": 1.5}),  # once hung scipy for minutes
        ("lm_elastic", {"compliance_prior": float("inf")}),
        ("ekf", {"iterations": "2"}),
        ("ekf", {"model_sigma_um": 1e300}),
        ("iterative_jacobian", {"gain": -1.0}),
        ("rl", {"checkpoint": ""}),
    ],
)
def test_calibrator_options_are_type_checked(kind, options):
    with pytest.raises(ConfigError) as err:
        make_calibrator(kind, options)
    assert err.value.field == f"calibrators[{kind}].options.{next(iter(options))}"


def test_cli_prints_one_line_and_exits_2(tmp_path):
    p = tmp_path / "bomb.yaml"
    p.write_text(BOMB)
    proc = subprocess.run(
        [sys.executable, "-m", "fleetcal.cli.main", "run", str(p)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "aliases" in proc.stderr and len(proc.stderr) < 1000
