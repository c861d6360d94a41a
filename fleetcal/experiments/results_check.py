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
    arms = _arm_ids(doc, path)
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
        robots = ep.get("robots")
        robots = robots if isinstance(robots, list) else []
        if not all(isinstance(r, dict) for r in robots):
            raise ConfigError(path, f"{where}.robots", "holds an entry that is not an arm record")
        ids = [r.get("id") for r in robots]
        if ids != arms:
            raise ConfigError(
                path, f"{where}.robots", f"arms {ids}, the scenario's are {arms} (in its order)"
            )
        for a, robot in enumerate(robots):
            _check_robot(robot, path, f"{where}.robots.{a}")
            trace = robot.get("trace_mm") if isinstance(robot, dict) else None
            field = f"{where}.robots.{a}.trace_mm"
            if not isinstance(trace, list) or len(trace) != length:
                got = len(trace) if isinstance(trace, list) else type(trace).__name__
                raise ConfigError(path, field, f"needs {length} values (iterations + 1), got {got}")
            if not all(_number(v) for v in trace):
                raise ConfigError(path, field, "holds a value that is not a number")

    _paired(seen, names, path)


#: per-arm values the tables read: numbers, or null where the run could not measure one
NUMBER_OR_NULL = ("crb_mm", "extrapolation_mm", "crb_extrapolation_mm")
NUMBER_LISTS = ("iso_ap_mm", "iso_rp_mm", "final_x", "delivered")


def _arm_ids(doc: dict[str, Any], path: Path) -> list[Any]:
    try:
        return [r["id"] for r in doc["scenario"]["cell"]["robots"]]
    except (KeyError, TypeError):
        why = "missing (not a complete results file)"
        raise ConfigError(path, "scenario.cell.robots", why) from None


def _check_robot(robot: dict[str, Any], path: Path, where: str) -> None:
    for key in NUMBER_OR_NULL:
        if key not in robot:
            raise ConfigError(path, f"{where}.{key}", "missing (not a complete results file)")
        if robot[key] is not None and not _number(robot[key]):
            raise ConfigError(path, f"{where}.{key}", "is not a number or null")
    for key in NUMBER_LISTS:
        values = robot.get(key)
        if not isinstance(values, list) or not all(v is None or _number(v) for v in values):
            raise ConfigError(path, f"{where}.{key}", "needs a list of numbers")


def _paired(seen: set[tuple[Any, Any]], names: set[Any], path: Path) -> None:
    """Every calibrator ran the same episodes: the comparison is paired by seed, and a row
    over fewer seeds than another is not comparable with it."""
    per: dict[Any, list[Any]] = {n: [] for n in names}
    for name, episode in seen:
        per[name].append(episode)
    grids = {n: sorted(e, key=repr) for n, e in per.items()}
    first = next(iter(sorted(grids, key=repr)))
    for name, eps in sorted(grids.items(), key=lambda kv: repr(kv[0])):
        if eps != grids[first]:
            raise ConfigError(
                path,
                "episodes",
                f"calibrator {name!r} has episodes {eps}, {first!r} has {grids[first]}: rows "
                "are compared paired by seed, so every calibrator needs the same episodes",
            )


def _number(v: object) -> bool:
    """A float or int (NaN included: a diverged estimate writes it), not null or text."""
    return isinstance(v, int | float) and not isinstance(v, bool)
