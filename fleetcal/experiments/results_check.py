"""What a results.json must hold before a report reads it: a hand-edited or damaged file
gets one line naming what is wrong, instead of a table that quietly means something else
(a row for a calibrator the run never had, a trace cut short, a seed counted twice)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fleetcal.cells.errors import ConfigError

RESULTS_SCHEMA = "fleetcal.results/1"


def check_results(doc: dict[str, Any], path: Path) -> None:
    """Raise ConfigError (naming the file and field) unless doc is a whole results document."""
    if doc.get("schema") != RESULTS_SCHEMA:
        raise ConfigError(
            path, "schema", f"{doc.get('schema')!r}: this version reads {RESULTS_SCHEMA!r}"
        )
    for key in ("scenario", "calibrators", "episodes"):
        if key not in doc:
            raise ConfigError(path, key, "missing (not a complete results file)")
    episodes, calibrators = doc["episodes"], doc["calibrators"]
    if not isinstance(episodes, list) or not episodes:
        raise ConfigError(path, "episodes", "empty: the run recorded no episode")
    if not isinstance(calibrators, list) or not calibrators:
        raise ConfigError(path, "calibrators", "empty or missing")
    names = {c.get("name") for c in calibrators if isinstance(c, dict)}
    try:
        length = int(doc["scenario"]["iterations"]) + 1
    except (KeyError, TypeError, ValueError):
        raise ConfigError(path, "scenario.iterations", "missing or not a number") from None
    seen: set[tuple[Any, Any]] = set()
    for i, ep in enumerate(episodes):
        where = f"episodes.{i}"
        if not isinstance(ep, dict):
            raise ConfigError(path, where, "not an episode record")
        if ep.get("calibrator") not in names:
            raise ConfigError(
                path, f"{where}.calibrator", f"{ep.get('calibrator')!r} is not in calibrators"
            )
        key = (ep.get("calibrator"), ep.get("episode"))
        if key in seen:
            raise ConfigError(path, where, f"calibrator {key[0]!r} episode {key[1]!r} twice")
        seen.add(key)
        for a, robot in enumerate(ep.get("robots") or []):
            trace = robot.get("trace_mm") if isinstance(robot, dict) else None
            field = f"{where}.robots.{a}.trace_mm"
            if not isinstance(trace, list) or len(trace) != length:
                got = len(trace) if isinstance(trace, list) else type(trace).__name__
                raise ConfigError(path, field, f"needs {length} values (iterations + 1), got {got}")
            if not all(_number(v) for v in trace):
                raise ConfigError(path, field, "holds a value that is not a number")


def _number(v: object) -> bool:
    """A float or int (NaN included: a diverged estimate writes it), not null or text."""
    return isinstance(v, int | float) and not isinstance(v, bool)
