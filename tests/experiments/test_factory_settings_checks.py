"""Factory settings are checked whole at load: each scheduler's coordinator config too, so a
bad key fails before the first scheduler runs, naming the settings file, line and key."""

from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.experiments.factory_settings import load_settings

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "fleet_factory.yaml"
SHIPPED = (ROOT / "scenarios" / "fleet_factory.factory.yml").read_text()


def _load(tmp_path, text: str):
    path = tmp_path / "f.yml"
    path.write_text(text)
    return path, lambda: load_settings(SCENARIO, path)


def test_a_misspelt_key_in_one_scheduler_names_that_scheduler(tmp_path):
    coarse = "limit_mm: 0.5, use_cusum: true, use_ewma: true,   # ignore"
    text = SHIPPED.replace(coarse, coarse.replace("limit_mm", "limit_mmm"))
    assert text != SHIPPED
    path, load = _load(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        load()
    said = str(exc.value)
    assert f"{path}:" in said and "'schedulers.detector_coarse.triggers.limit_mmm'" in said
    assert "unknown key" in said


def test_a_bad_common_value_names_the_coordinator_key(tmp_path):
    text = SHIPPED.replace("ack_timeout_s: 1.0", "ack_timeout_s: 0")
    assert text != SHIPPED
    _, load = _load(tmp_path, text)
    with pytest.raises(ConfigError, match=r"'coordinator\.scheduler\.ack_timeout_s'.*greater"):
        load()


def test_a_bad_site_is_refused_at_load(tmp_path):
    _, load = _load(tmp_path, 'site: "a/b"\n')
    with pytest.raises(ConfigError, match=r"f\.yml:1: field 'site' invalid site name"):
        load()


def test_the_shipped_settings_pass(tmp_path):
    _, load = _load(tmp_path, SHIPPED)
    assert "detector_coarse" in load().schedulers
