"""The resolved scenario a run records (results.json "scenario"): every default filled in,
and nothing its own checks would refuse when the record is loaded again.

A scenario's checks refuse keys that do nothing where they are written (a trajectory's
cycle payload on a grid program, a joint fault's offset on a thermal ramp, hardening with
compliance off): those are the user's typos. A plain dump writes every field, those too, at
their defaults, so the record of a run could not be run again. Here they are left out, and
so are disturbances a run shortened by an override never reached; robot files and
checkpoints are written as absolute paths, so the record runs from any folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fleetcal.cells.robot import BUILTIN_ROBOTS
from fleetcal.cells.scenario_schema import (
    COMMON_DISTURBANCE_FIELDS,
    DISTURBANCE_FIELDS,
    TRAJECTORY_ONLY,
    Scenario,
)

#: an effect and the one it shapes: with that one off, its section does nothing
NEEDS = (("hardening", "compliance"), ("gradient", "thermal"))


def resolved(scenario: Scenario, base_dir: Path | None = None) -> dict[str, Any]:
    """The scenario as JSON data, defaults filled in, keys that do nothing where they sit
    left out. Scenario.model_validate of it equals scenario, except for what it never
    reached (disturbances past its iterations) and paths made absolute (base_dir: the
    scenario file's folder, where its relative robot files are looked up first)."""
    doc = scenario.model_dump(mode="json")
    effects = doc["effects"]
    for name, needs in NEEDS:
        # enabled with `needs` off can only be the unwritten default (a written one is
        # refused); a section written switched off is kept as written
        if not effects[needs]["enabled"] and effects[name]["enabled"]:
            effects.pop(name)
    if doc["poses"]["program"] != "trajectory":
        for key in TRAJECTORY_ONLY:
            doc["poses"].pop(key)
    doc["disturbances"] = [d for d in doc["disturbances"] if d["start"] < doc["iterations"]]
    for d in doc["disturbances"]:
        keep = COMMON_DISTURBANCE_FIELDS | DISTURBANCE_FIELDS[d["type"]]
        for key in [k for k in d if k not in keep]:
            d.pop(key)
    for robot in doc["cell"]["robots"]:
        if robot["model"] not in BUILTIN_ROBOTS:
            robot["model"] = _absolute(robot["model"], base_dir)
    for row in doc["calibrators"]:
        path = row["options"].get("checkpoint")
        if isinstance(path, str):
            row["options"]["checkpoint"] = _absolute(path, None)  # already found beside it
    return doc


def _absolute(path: str, base_dir: Path | None) -> str:
    """A file path as the loader finds it (beside the scenario first, then the working
    directory), absolute."""
    p = Path(path)
    if not p.is_absolute() and base_dir is not None:
        beside = base_dir / p
        p = beside if beside.exists() or not p.exists() else p
    return str(p.absolute())
