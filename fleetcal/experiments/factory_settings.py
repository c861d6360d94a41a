"""Settings of the fleet_factory comparison: the cells built from a cell scenario, the robots'
production / calibration model, and the schedulers as coordinator-config overrides.

They live in a sibling file ``<scenario stem>.factory.yml`` next to the cell scenario, so the
scenario itself stays an ordinary cell scenario that ``fleetcal run`` (and the scenario registry
test, which globs ``*.yaml``) can load. Every key is optional; units SI unless the key says so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from fleetcal.cells.validation import field_and_message, first_error, validate_document
from fleetcal.cells.yaml_source import YamlDocument, load_yaml


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CellSpec(_Strict):
    """One cell of the factory: a copy of the scenario's cell with its own seed (the scenario's
    episode number) and its disturbances shifted by ``disturbance_shift`` iterations."""

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    episode: int = Field(0, ge=0)
    disturbance_shift: int = 0


def _default_cells() -> list[CellSpec]:
    return [
        CellSpec(name="cell1", episode=0, disturbance_shift=0),
        CellSpec(name="cell2", episode=1, disturbance_shift=37),
        CellSpec(name="cell3", episode=2, disturbance_shift=-41),
    ]


def _default_schedulers() -> dict[str, dict[str, Any]]:
    off = {
        "use_limit": False,
        "use_cusum": False,
        "use_ewma": False,
        "payload_change_kg": None,
        "maintenance_period_s": None,
    }
    return {
        "none": {"triggers": off},
        "periodic": {"triggers": {**off, "maintenance_period_s": 6 * 3600.0}},
        "threshold": {"triggers": {**off, "use_limit": True, "limit_mm": 0.4}},
        "detector": {
            "triggers": {
                **off,
                "use_limit": True,
                "limit_mm": 0.5,
                "use_cusum": True,
                "use_ewma": True,
                "payload_change_kg": 0.5,
            }
        },
    }


class FactorySettings(_Strict):
    site: str = "factory"
    cells: list[CellSpec] = Field(default_factory=_default_cells, min_length=1)
    cell_spacing_m: float = Field(10.0, gt=0, description="floor distance between cells (y)")
    iterations: int | None = Field(None, ge=1, description="default: the scenario's")
    commission_iterations: int = Field(6, ge=1, description="initial calibration, not scored")
    calibration_iterations: int = Field(4, ge=1, description="downtime of one recalibration")
    calibrator: str = "lm"
    calibrator_options: dict[str, Any] = Field(default_factory=dict)
    tolerance_mm: float = Field(0.5, gt=0, description="true E_rms above this is out of tolerance")
    telemetry_ewma_lambda: float = Field(0.2, gt=0, le=1)
    command_wait_s: float = Field(
        0.03, ge=0, description="wall time the robots wait for commands after each publish"
    )
    k_per_cell: int = Field(2, ge=1)
    #: the coordinator config every scheduler starts from; each scheduler's dict is merged in
    coordinator: dict[str, Any] = Field(
        default_factory=lambda: {
            "stale_after_s": 20.0,
            "scheduler": {"ack_timeout_s": 1.0, "calibration_timeout_s": 120.0},
            "triggers": {"baseline_n": 10},
            "budget": {"horizon_s": 8 * 3600.0, "false_alarms": 1.0},
        }
    )
    schedulers: dict[str, dict[str, Any]] = Field(default_factory=_default_schedulers)
    default_schedulers: list[str] = Field(
        default_factory=lambda: ["periodic", "threshold", "detector"]
    )


def settings_path(scenario: str | Path) -> Path:
    p = Path(scenario)
    return p.with_name(f"{p.stem}.factory.yml")


def load_settings(scenario: str | Path, path: str | Path | None = None) -> FactorySettings:
    """Settings from ``path``, else from the scenario's sibling file, else the defaults."""
    p = Path(path) if path is not None else settings_path(scenario)
    if path is None and not p.exists():
        return FactorySettings()
    doc = load_yaml(p)
    if doc.data is None:
        return FactorySettings()
    keys = "scenarios/fleet_factory.factory.yml (every key, commented)"
    settings = validate_document(doc, FactorySettings, schema_doc=keys)
    check_coordinator_configs(settings, doc)
    return settings


def check_coordinator_configs(settings: FactorySettings, doc: YamlDocument) -> None:
    """Every scheduler's coordinator config (`coordinator` merged with its own entry, and the
    site) checked at load: a bad key would otherwise fail only when that scheduler's daemon
    starts, minutes in, after the schedulers before it. The error names the key where the
    file has it: the scheduler's own entry, else `coordinator`, else `site`."""
    from fleetcal.fleet.config import CoordinatorConfig

    keys = "docs/fleet.md (section Running the daemon)"
    for name, extra in settings.schedulers.items():
        cfg = {**deep_merge(settings.coordinator, extra), "site": settings.site}
        try:
            CoordinatorConfig.model_validate(cfg)
        except ValidationError as exc:
            field, message = field_and_message(first_error(exc.errors()), schema_doc=keys)
            if field == "site":
                raise doc.error("site", message) from None
            if _holds(extra, field):
                raise doc.error(f"schedulers.{name}.{field}", message) from None
            raise doc.error(f"coordinator.{field}", message) from None


def _holds(tree: dict[str, Any], field: str) -> bool:
    """Whether the nested dict has the dotted key path `field` (or its first part, for a
    key whose list index the path goes on into)."""
    node: Any = tree
    for part in field.split("."):
        if not isinstance(node, dict) or part not in node:
            return node is not tree and not isinstance(node, dict)
        node = node[part]
    return True


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = (
            deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
        )
    return out
