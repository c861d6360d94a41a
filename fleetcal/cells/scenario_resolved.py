"""The resolved scenario a run records (results.json "scenario"): every default filled in,
and nothing its own checks would refuse when the record is loaded again.

A scenario's checks refuse keys that do nothing where they are written (a trajectory's
cycle payload on a grid program, a joint fault's offset on a thermal ramp, hardening with
compliance off): those are the user's typos. A plain dump writes every field, those too, at
their defaults, so the record of a run could not be run again. Here they are left out: the
same scenario comes back, field for field.
"""

from __future__ import annotations

from typing import Any

from fleetcal.cells.scenario_schema import (
    COMMON_DISTURBANCE_FIELDS,
    DISTURBANCE_FIELDS,
    TRAJECTORY_ONLY,
    Scenario,
)

#: an effect and the one it shapes: with that one off, its section does nothing
NEEDS = (("hardening", "compliance"), ("gradient", "thermal"))


def resolved(scenario: Scenario) -> dict[str, Any]:
    """The scenario as JSON data, defaults filled in, keys that do nothing where they sit
    left out; Scenario.model_validate of it equals scenario."""
    doc = scenario.model_dump(mode="json")
    effects = doc["effects"]
    for name, needs in NEEDS:
        if not effects[needs]["enabled"]:
            effects.pop(name)  # at its defaults: a written one is refused with `needs` off
    if doc["poses"]["program"] != "trajectory":
        for key in TRAJECTORY_ONLY:
            doc["poses"].pop(key)
    for d in doc["disturbances"]:
        keep = COMMON_DISTURBANCE_FIELDS | DISTURBANCE_FIELDS[d["type"]]
        for key in [k for k in d if k not in keep]:
            d.pop(key)
    return doc
