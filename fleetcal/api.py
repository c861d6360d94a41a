"""The notebook API: ``fleetcal.run(...)`` returns a :class:`Results` and writes nothing unless
asked. The same runner as ``fleetcal run``; results are the same document (``results.json``).

    import fleetcal
    res = fleetcal.run("quickstart", episodes=4, calibrators=["lm", "ekf"])
    res.table()            # list of plain dicts, one per calibrator and robot
    res.write("runs/mine") # results.json + plots, only when you ask
"""

from __future__ import annotations

import json
import numbers
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import LoadedScenario
from fleetcal.cells.scenario_loader import load_scenario as _load
from fleetcal.experiments.engine import ENGINES
from fleetcal.experiments.runner import (
    RunRequest,
    check_calibrators,
    prepare,
    run_scenario,
    write_results,
)
from fleetcal.experiments.summary import summary_document

__all__ = ["Results", "load_scenario", "run"]


def load_scenario(source: str | Path | Mapping[str, Any]) -> LoadedScenario:
    """A scenario (a shipped name, a YAML path or a dict of the file's keys) validated as
    `fleetcal run` validates it: the schema, then every calibrator's kind, option names and
    values and checkpoint files; errors are ConfigErrors naming the field."""
    loaded = _load(source)
    check_calibrators(loaded, None)
    return loaded


@dataclass(frozen=True)
class Results:
    """One run: ``doc`` is exactly what ``fleetcal run`` writes to ``results.json``."""

    doc: dict[str, Any]

    @property
    def episodes(self) -> list[dict[str, Any]]:
        """Per calibrator and episode: seed, and per robot the E_rms trace and more (mm)."""
        return self.doc["episodes"]

    @property
    def scenario(self) -> dict[str, Any]:
        return self.doc["scenario"]

    def table(self) -> list[dict[str, Any]]:
        """The summary table as plain dicts (no pandas needed): one row per calibrator and
        robot, each statistic as ``{"mean", "std", "ci95", "n"}``; ``ci95`` is
        ``[None, None]`` below five samples, where the printed table says too few."""
        return summary_document(self.doc)

    def final_mm(self) -> dict[str, float]:
        """Mean final E_rms per ``calibrator/robot`` (the table's robot label: its id and model
        in a cell of several, so a cell's two UR5s are two entries)."""
        return {f"{r['calibrator']}/{r['robot']}": r["final_mm"]["mean"] for r in self.table()}

    def to_json(self, path: str | Path | None = None) -> str:
        """The results document as JSON text; also written to ``path`` when given."""
        text = json.dumps(self.doc, indent=1)
        if path is not None:
            Path(path).write_text(text, encoding="utf-8")
        return text

    def plot(self, out_dir: str | Path) -> list[Path]:
        """convergence.png, final_error.png (and disturbances.png) into ``out_dir``."""
        from fleetcal.experiments.plots import write_all

        return write_all(self.doc, Path(out_dir))

    def write(self, out_dir: str | Path, plots: bool = True) -> Path:
        """results.json (and the plots) into ``out_dir``, as ``fleetcal run --out`` does."""
        path = write_results(self.doc, Path(out_dir))
        if plots:
            self.plot(out_dir)
        return path

    def __repr__(self) -> str:
        sc = self.scenario
        lines = [f"Results({sc['name']}: {len(self.episodes)} episode runs, final E_rms mm)"]
        lines += [f"  {k:<28} {v:.3f}" for k, v in self.final_mm().items()]
        return "\n".join(lines)


def run(
    scenario: str | Path | Mapping[str, Any] | LoadedScenario,
    *,
    episodes: int | None = None,
    iterations: int | None = None,
    calibrators: Sequence[str] | None = None,
    workers: int = 1,
    out: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    engine: str = "local",
    address: str | None = None,
) -> Results:
    """Run a scenario (a shipped name, a YAML path or a dict of the file's keys) and return its
    results; with ``out`` also write results.json and the plots there. ``engine="ray"`` runs
    the episodes as Ray tasks (on ``address``, or a local cluster of ``workers`` CPUs) with
    the same results (docs/sweeps.md)."""
    if isinstance(scenario, LoadedScenario):  # its file when it has one (relative robot files)
        source = scenario.path if scenario.path is not None else scenario.doc.data
    else:
        source = scenario
    if isinstance(source, Mapping):
        load_scenario(source)  # errors name the field before any work
    if calibrators is not None and not isinstance(calibrators, str):
        calibrators = list(calibrators)  # once: an iterator would be empty the second time
    if isinstance(calibrators, str) or (calibrators is not None and not calibrators):
        raise ConfigError(
            None, "calibrators", f"a non-empty list of names, e.g. ['lm'] (got {calibrators!r})"
        )
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise ConfigError(None, "workers", f"an integer >= 1 (got {workers!r})")
    if progress is not None and not callable(progress):  # found now, not after an episode
        raise ConfigError(
            None, "progress", f"a callable progress(done, total), or None (got {progress!r})"
        )
    if engine not in ENGINES:
        raise ConfigError(None, "engine", f"one of {list(ENGINES)} (got {engine!r})")
    if address is not None and engine != "ray":
        raise ConfigError(
            None, "address", f"a Ray cluster's address needs engine='ray' (got {engine!r})"
        )
    req = RunRequest(
        source,
        episodes,
        iterations,
        Path(out) if out is not None else None,
        list(calibrators) if calibrators is not None else None,
        int(workers),
        engine,
        address,
    )
    try:
        prep = prepare(req)
    except ConfigError as exc:
        raise _as_argument(exc) from None
    for line in prep.warnings:
        warnings.warn(_OPTION.sub(lambda m: f"{m.group(1)}=", line), stacklevel=2)
    try:
        res = Results(run_scenario(req, progress, prepared=prep))
        if out is not None:
            res.write(out)
    except ConfigError as exc:
        raise _as_argument(exc) from None
    return res


# The runner speaks of command-line options; from Python they are run()'s arguments.
_OPTION = re.compile(r"--(episodes|iterations|calibrators|engine|workers|address|out) ?")


def _as_argument(exc: ConfigError) -> ConfigError:
    """exc naming run()'s argument where it names the command-line option."""
    m = _OPTION.fullmatch(exc.field + " ") if exc.field.startswith("--") else None
    if m is None:
        return exc
    return ConfigError(exc.file, m.group(1), exc.message, exc.line)
