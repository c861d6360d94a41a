"""Load a scenario file into a validated Scenario plus its resolved robots."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import Robot, load_robot
from fleetcal.cells.scenario_catalog import resolve
from fleetcal.cells.scenario_schema import Scenario
from fleetcal.cells.validation import validate_document
from fleetcal.cells.yaml_source import YamlDocument, load_yaml, parse_yaml


@dataclass(frozen=True)
class LoadedScenario:
    scenario: Scenario
    path: Path | None
    robots: tuple[Robot, ...]
    arms: tuple[ArmGeometry, ...]
    doc: YamlDocument

    @property
    def robot_ids(self) -> list[str]:
        return [r.id for r in self.scenario.cell.robots]


def _files_beside(scenario: Scenario, base_dir: Path | None) -> Scenario:
    """Calibrators' `checkpoint` files given as relative paths are looked up beside the
    scenario file, as its robot files are (a path that exists only from the working
    directory still works there, as it always did)."""
    if base_dir is None:
        return scenario
    entries = []
    for entry in scenario.calibrators:
        path = entry.options.get("checkpoint")
        if isinstance(path, str) and not Path(path).is_absolute():
            beside = base_dir / path
            if beside.exists() or not Path(path).exists():
                entry = entry.model_copy(
                    update={"options": {**entry.options, "checkpoint": str(beside)}}
                )
        entries.append(entry)
    return scenario.model_copy(update={"calibrators": entries})


def _resolve(doc: YamlDocument, scenario: Scenario) -> LoadedScenario:
    base_dir = doc.path.parent if doc.path is not None else None
    scenario = _files_beside(scenario, base_dir)
    robots = []
    for i, entry in enumerate(scenario.cell.robots):
        field = f"cell.robots.{i}.model"
        try:
            robots.append(load_robot(entry.model, base_dir))
        except ConfigError as exc:
            if exc.file and doc.path and exc.message.startswith("robot file "):
                raise doc.error(field, f"{exc.message}: {exc.file}") from None
            if exc.file and doc.path is None and exc.message.startswith("robot file not found"):
                cwd = "a scenario given as a dict has no folder: relative paths are the working"
                raise doc.error(field, f"{exc.message}: {exc.file} ({cwd} directory's)") from None
            if exc.file is None:  # a path that cannot even be looked up: point at the field
                raise doc.error(field, exc.message) from None
            raise
    arms = tuple(
        ArmGeometry.mounted(rb, e.base.position_m, e.base.rpy_deg)
        for rb, e in zip(robots, scenario.cell.robots, strict=True)
    )
    return LoadedScenario(scenario, doc.path, tuple(robots), arms, doc)


def load_scenario(source: str | Path | Mapping[str, Any], **replaced: Any) -> LoadedScenario:
    """A scenario from a YAML file, a shipped scenario's name (``"quickstart"``) or a dict
    with the file's keys (relative robot files then resolve against the working directory).
    `replaced` top-level keys (``iterations=60``) stand in the file's place before it is
    checked, so the checks that depend on them (a disturbance's start) see the run's values."""
    if isinstance(source, Mapping):
        doc = YamlDocument(dict(source), {}, None)
    else:
        doc = load_yaml(resolve(source))
    if replaced and isinstance(doc.data, dict):
        doc = YamlDocument({**doc.data, **replaced}, doc.lines, doc.path)
    return _resolve(doc, validate_document(doc, Scenario))


def scenario_from_text(text: str, path: Path | None = None) -> LoadedScenario:
    doc = parse_yaml(text, path)
    return _resolve(doc, validate_document(doc, Scenario))


def with_overrides(loaded: LoadedScenario, **changes) -> LoadedScenario:
    """Copy with top-level fields replaced (e.g. episodes from the command line)."""
    return LoadedScenario(
        loaded.scenario.model_copy(update=changes),
        loaded.path,
        loaded.robots,
        loaded.arms,
        loaded.doc,
    )
