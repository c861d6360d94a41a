"""`fleetcal run`: every calibrator x every episode of a scenario, paired by seed.

Episodes run in worker processes or as Ray tasks (experiments/engine.py); each episode's
randomness comes only from (scenario seed, episode index), so results do not depend on
--workers or --engine. Results are written atomically: a failed run leaves no results.json
that looks complete.
"""

from __future__ import annotations

import contextlib
import json
import numbers
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args

import numpy as np

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.plausibility import plausibility_warnings
from fleetcal.cells.robot import tool_point_warning
from fleetcal.cells.scenario_catalog import resolve
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario
from fleetcal.cells.scenario_resolved import resolved
from fleetcal.cells.scenario_schema import CalibratorEntry, Scenario
from fleetcal.experiments.engine import EngineSpec, open_engine, sized_pools
from fleetcal.experiments.episode import EpisodeResult, run_episode
from fleetcal.experiments.extrapolation_warnings import missing_extrapolation_warnings
from fleetcal.experiments.identifiability_warnings import underdetermined_warnings
from fleetcal.experiments.kernel_warmup import warm_up
from fleetcal.experiments.provenance import stamp
from fleetcal.experiments.recorded_world import RecordedWorld
from fleetcal.experiments.results_check import RESULTS_SCHEMA
from fleetcal.experiments.run_journal import RunJournal
from fleetcal.policies.checkpoint_check import unusable_reason
from fleetcal.policies.options import check_options
from fleetcal.policies.registry import option_names


@dataclass(frozen=True)
class RunRequest:
    scenario_path: str | Path | Mapping[str, Any]  # a file, a shipped name or a dict
    episodes: int | None = None
    iterations: int | None = None
    out_dir: Path | None = None
    calibrators: list[str] | None = None
    workers: int = 1
    engine: str = "local"  # local | ray (experiments/engine.py)
    address: str | None = None  # an existing Ray cluster; None: a local one of `workers` CPUs


def check_calibrators(loaded: LoadedScenario, names: list[str] | None) -> list[CalibratorEntry]:
    """Entries to run (all, or those named on the command line, built-in kinds allowed);
    unknown names or options are ConfigErrors naming the field."""
    entries = list(loaded.scenario.calibrators)
    index = {e.name: i for i, e in enumerate(entries)}
    if names:
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:  # the same row twice would pool each seed twice in the statistics
            raise ConfigError(
                loaded.path, "--calibrators", f"names {twice} more than once: list each once"
            )
        builtin = get_args(CalibratorEntry.model_fields["kind"].annotation)
        chosen = []
        for n in names:
            if n in index:
                chosen.append(entries[index[n]])
            elif n in builtin:
                chosen.append(CalibratorEntry(name=n, kind=n))
            else:
                raise ConfigError(
                    loaded.path,
                    "--calibrators",
                    f"unknown calibrator '{n}'; the scenario "
                    f"defines {sorted(index)}, built-in kinds are {list(builtin)}",
                )
        entries = chosen
    for entry in entries:
        valid = option_names(entry.kind)
        where = f"calibrators.{index.get(entry.name, 0)}"
        for key in entry.options:
            if key not in valid:
                raise loaded.doc.error(
                    f"{where}.options.{key}",
                    f"unknown option for kind '{entry.kind}'; valid: {valid}",
                )
        try:  # values too, before any episode runs: the error names the file and line
            check_options(entry.kind, dict(entry.options))
        except ConfigError as exc:
            raise loaded.doc.error(f"{where}.{exc.field}", exc.message) from None
        checkpoint = entry.options.get("checkpoint")
        if entry.kind in ("rl", "rl_bank") and checkpoint is not None:
            why = unusable_reason(entry.kind, checkpoint)
            if why is not None:
                raise loaded.doc.error(f"{where}.options.checkpoint", why)
    return entries


def load_for_run(source: str | Path | Mapping[str, Any], iterations: int | None) -> LoadedScenario:
    """The scenario as a run with this --iterations loads it: a disturbance past the file's
    own iterations, which the override reaches, is checked against the run's iterations."""
    try:
        return load_scenario(source)
    except ConfigError as exc:
        if iterations is None or "never happens" not in exc.message:
            raise
        return load_scenario(source, iterations=_within_bounds("iterations", iterations))


def _loaded(source: str | Mapping[str, Any], overrides: dict) -> LoadedScenario:
    loaded = load_for_run(source, overrides.get("iterations"))  # in a worker, as in prepare
    if overrides:
        from fleetcal.cells.scenario_loader import with_overrides

        loaded = with_overrides(loaded, **overrides)
    return loaded


def _episode_job(
    source: str | Mapping[str, Any], overrides: dict, entry: dict, episode: int
) -> EpisodeResult:
    loaded, row = _loaded(source, overrides), CalibratorEntry(**entry)
    warm_up(loaded, [row], episode)  # once per worker process, world and row
    return run_episode(loaded, row, episode)


def _world_job(
    source: str | Mapping[str, Any], overrides: dict, entries: list[dict], episode: int
) -> list[EpisodeResult]:
    """Every calibrator on one world, simulated once (RecordedWorld)."""
    loaded, rows = _loaded(source, overrides), [CalibratorEntry(**e) for e in entries]
    warm_up(loaded, rows, episode)  # once per worker process, world and row
    world = RecordedWorld(loaded, episode)
    return [run_episode(loaded, row, episode, world=world) for row in rows]


def _num(values: np.ndarray, a: int) -> float | None:
    """JSON-safe float of entry a (None where missing or NaN)."""
    if a >= len(values) or not np.isfinite(values[a]):
        return None
    return float(values[a])


def episode_record(r: EpisodeResult, models: list[str]) -> dict:
    robots = []
    for a, rid in enumerate(r.robot_ids):
        robots.append(
            {
                "id": rid,
                "model": models[a],
                "trace_mm": r.trace_mm[a].tolist(),
                "residual_mm": [None if np.isnan(v) else float(v) for v in r.residual_mm[a]],
                "delivered": r.delivered[a].tolist(),
                "skipped_collision": r.skipped_collision[a].tolist(),
                "lost_occlusion": r.lost_occlusion[a].tolist(),
                "temperature_K": r.temperature_K[a].tolist(),
                "update_ms_mean": float(np.mean(r.update_ms[a])),
                "update_ms_max": float(np.max(r.update_ms[a])),
                "iso_ap_mm": r.iso_ap_mm[a].tolist(),
                "iso_rp_mm": r.iso_rp_mm[a].tolist(),
                "final_x": r.final_x[a].tolist(),
                "extrapolation_mm": _num(r.extrapolation_mm, a),
                "crb_mm": _num(r.crb_mm, a),
                "crb_extrapolation_mm": _num(r.crb_extrapolation_mm, a),
            }
        )
    return {
        "calibrator": r.calibrator,
        "episode": r.episode,
        "seed": {"entropy": r.seed_entropy, "spawn_key": r.seed_spawn_key},
        "identifiable": r.identifiable,
        "robots": robots,
    }


def _run_with_telemetry(
    loaded: LoadedScenario,
    jobs: list[tuple[CalibratorEntry, int]],
    endpoint: str,
    site: str | None,
    warn: Callable[[str], None] | None,
    finished: Callable[[EpisodeResult], None],
) -> None:
    """Every job in this process, as successive sessions of one cell's robots; each result
    goes to finished."""
    from fleetcal.experiments.telemetry_observer import DEFAULT_SITE, TelemetryObserver

    sc = loaded.scenario
    check_telemetry_names(loaded)
    obs = TelemetryObserver(
        endpoint, sc.name, loaded.robot_ids, sc.iteration_period_s, site or DEFAULT_SITE
    )
    try:
        problem = obs.check_coordinator()
        if problem and warn:
            warn(problem)
        for e, ep in jobs:
            obs.start_session(e.name, ep)
            finished(run_episode(loaded, e, ep, observer=obs))
    finally:
        obs.close()


def check_telemetry_names(loaded: LoadedScenario) -> None:
    """The cell and robot names the telemetry keys are built of, before any session opens:
    a scenario may use names (and lengths) that zenoh keys reserve."""
    from fleetcal.experiments.telemetry_observer import cell_name
    from fleetcal.fleet.keys import valid_name

    cell = cell_name(loaded.scenario.name)
    rule = "use 1-64 of [A-Za-z0-9_-.] that is not a reserved key word (telemetry, cmd, ...)"
    if not valid_name(cell):
        raise loaded.doc.error("name", f"{cell!r} cannot name a telemetry cell: {rule}")
    for i, rid in enumerate(loaded.robot_ids):
        if not valid_name(f"{cell}.{rid}"):
            raise loaded.doc.error(
                f"cell.robots.{i}.id",
                f"telemetry names this robot {cell}.{rid!r}: {rule} (a shorter id or name)",
            )


@dataclass(frozen=True)
class PreparedRun:
    """A checked request: the scenario with overrides applied and the calibrators to run."""

    source: Path | Mapping[str, Any]
    loaded: LoadedScenario
    overrides: dict
    entries: list[CalibratorEntry]
    warnings: list[str] = field(default_factory=list)  # said before the run starts


def prepare(req: RunRequest) -> PreparedRun:
    """Load and check everything a run needs (bad input fails here, before any episode)."""
    source = (
        req.scenario_path if isinstance(req.scenario_path, Mapping) else resolve(req.scenario_path)
    )
    loaded = load_for_run(source, req.iterations)
    overrides = {
        key: _within_bounds(key, value)
        for key, value in (("episodes", req.episodes), ("iterations", req.iterations))
        if value is not None
    }
    if overrides:
        from fleetcal.cells.scenario_loader import with_overrides

        loaded = with_overrides(loaded, **overrides)
    entries = check_calibrators(loaded, req.calibrators)
    sim = CellSimulation(loaded, 0)  # fail fast on unreachable regions before any worker
    said = cut_disturbances(loaded) + tool_point_warnings(loaded) + payload_warnings(loaded)
    said += plausibility_warnings(loaded) + underdetermined_warnings(sim)
    said += missing_extrapolation_warnings(sim)
    return PreparedRun(source, loaded, overrides, entries, said)


def cut_disturbances(loaded: LoadedScenario) -> list[str]:
    """One line per disturbance an --iterations override ends before (a file's own
    `iterations` may not): a quick look is allowed, but the run then lacks what the scenario
    is about, and says so."""
    sc = loaded.scenario
    cut = [(i, d) for i, d in enumerate(sc.disturbances) if d.start >= sc.iterations]
    return [
        f"--iterations {sc.iterations} ends before disturbances.{i} ({d.type}) starts at "
        f"iteration {d.start}: this run does not include it (give at least {d.start + 1})"
        for i, d in cut
    ]


def tool_point_warnings(loaded: LoadedScenario) -> list[str]:
    """One line per robot model whose tool point limits its calibration (robot.
    tool_point_warning), naming the robots that use it."""
    users: dict[str, list[str]] = {}
    for entry in loaded.scenario.cell.robots:
        users.setdefault(entry.model, []).append(entry.id)
    out = []
    for model, ids in users.items():
        why = tool_point_warning(loaded.robots[loaded.robot_ids.index(ids[0])])
        if why is not None:
            out.append(f"robot {', '.join(repr(i) for i in ids)} ({model}): {why}")
    return out


def payload_warnings(loaded: LoadedScenario) -> list[str]:
    """One line per robot that carries more than its file's rated payload at some point (its
    payload, a payload_change to it, plus the program's cycle payload): the twin bends under
    any mass, so such a run is valid physics but not a robot anyone would run."""
    sc = loaded.scenario
    out = []
    for entry, robot in zip(sc.cell.robots, loaded.robots, strict=True):
        changes = [
            d.payload_kg
            for d in sc.disturbances
            if d.type == "payload_change" and (d.robots == "all" or entry.id in d.robots)
        ]
        heaviest = max([entry.payload_kg, *changes]) + sc.poses.cycle_payload_kg
        if robot.rated_payload > 0 and heaviest > robot.rated_payload:
            out.append(
                f"robot {entry.id!r} ({entry.model}) carries up to {heaviest:g} kg, above its "
                f"rated payload of {robot.rated_payload:g} kg"
            )
    return out


def _within_bounds(key: str, value: object) -> int:
    """An episodes or iterations override, held to the bounds the file's own field has."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ConfigError(None, key, f"must be a whole number (got {value!r})")
    value = int(value)
    for bound in Scenario.model_fields[key].metadata:
        low, high = getattr(bound, "ge", None), getattr(bound, "le", None)
        if low is not None and value < low:
            raise ConfigError(None, key, f"must be >= {low} (got {value})")
        if high is not None and value > high:
            raise ConfigError(None, key, f"must be <= {high}, as in a scenario file (got {value})")
    return value


def run_scenario(
    req: RunRequest,
    progress: Callable[[int, int], None] | None = None,
    telemetry: str | None = None,
    *,
    site: str | None = None,
    warn: Callable[[str], None] | None = None,
    prepared: PreparedRun | None = None,
    journal: RunJournal | None = None,
    started: Callable[[], None] | None = None,
) -> dict:
    """Run everything, return the results document (not yet written).

    With telemetry (a zenoh endpoint) episodes run in this process and stream to the
    coordinator of ``site``, obeying its commands; --workers is then ignored. ``warn`` gets a
    one-line message when no coordinator answers. ``wall_time_s`` covers the episodes only:
    from their start (an engine's start included) to the last one's end, as the progress bar
    counts it; not :func:`prepare`, not the engine's shutdown. A ``journal`` (opened) gets
    each episode's record as it finishes; the episodes it already keeps are not run again.
    In one process every row first warms its kernels (kernel_warmup), before the clock;
    ``started`` is called as the clock starts (a progress bar's timer starts there too)."""
    prep = prepared or prepare(req)
    source, loaded, overrides, entries = prep.source, prep.loaded, prep.overrides, prep.entries
    sc = loaded.scenario
    jobs = [(e, ep) for e in entries for ep in range(sc.episodes)]
    models = [r.name for r in loaded.robots]
    kept = dict(journal.kept) if journal is not None else {}
    wanted = {(e.name, ep) for e, ep in jobs}
    records: dict[tuple[str, int], dict] = {k: v for k, v in kept.items() if k in wanted}
    todo = [(e, ep) for e, ep in jobs if (e.name, ep) not in records]
    if telemetry and req.workers > 1 and warn is not None:
        warn(
            f"--telemetry runs the episodes in this process, one after another, as a robot "
            f"would: --workers {req.workers} is not used"
        )
    if todo and (telemetry or (req.engine == "local" and req.workers <= 1)):
        with sized_pools():  # in this process: compiled before the clock (workers warm up there)
            warm_up(loaded, list({e.name: e for e, _ in todo}.values()), todo[0][1])
    if started:
        started()
    t0 = last = time.perf_counter()

    def finished(res: EpisodeResult) -> None:
        nonlocal last
        last = time.perf_counter()  # an engine's shutdown after the last episode is not theirs
        rec = episode_record(res, models)
        records[(res.calibrator, res.episode)] = rec
        if journal is not None:
            journal.add(rec)
        if progress:
            progress(len(records), len(jobs))

    if progress and records:
        progress(len(records), len(jobs))
    if not todo:
        pass  # a resumed run whose episodes were all kept
    elif telemetry:
        with sized_pools():
            _run_with_telemetry(loaded, todo, telemetry, site, warn, finished)
    elif req.engine == "local" and req.workers <= 1:
        with sized_pools():
            for ep in sorted({ep for _, ep in todo}):  # one simulation of each world
                world = RecordedWorld(loaded, ep)
                for e in [e for e, j in todo if j == ep]:
                    finished(run_episode(loaded, e, ep, world=world))
    elif task_per_world(sc.episodes, req.workers, req.address):
        worlds: dict[int, list[CalibratorEntry]] = {}
        for e, ep in todo:
            worlds.setdefault(ep, []).append(e)
        args = [
            (_picklable(source), overrides, [e.model_dump() for e in rows], ep)
            for ep, rows in worlds.items()
        ]
        with open_engine(EngineSpec(req.engine, req.workers, req.address)) as engine:
            for _, row in engine.imap(_world_job, args):
                for res in row:
                    finished(res)
    else:  # fewer worlds than workers: a task per calibrator and world
        args = [(_picklable(source), overrides, e.model_dump(), ep) for e, ep in todo]
        with open_engine(EngineSpec(req.engine, req.workers, req.address)) as engine:
            for _, res in engine.imap(_episode_job, args):
                finished(res)
    wall = last - t0
    return {
        "schema": RESULTS_SCHEMA,
        "scenario_file": None if isinstance(source, Mapping) else str(source),
        "scenario": resolved(sc, loaded.path.parent if loaded.path else None),
        "calibrators": [e.model_dump(mode="json") for e in entries],
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "wall_time_s": wall,
        "workers": 1 if telemetry else req.workers,  # what ran, not what was asked
        "engine": req.engine,
        **stamp(),
        "resumed_episode_runs": len(jobs) - len(todo),
        "episodes": [records[(e.name, ep)] for e, ep in jobs],
    }


def unmeasured(doc: dict) -> list[str]:
    """One line per robot that delivered no reading in any episode (every pose collided or
    was hidden from the tracker): its rows are the uncalibrated model, not a result."""
    totals: dict[str, list[int]] = {}
    for ep in doc["episodes"]:
        for r in ep["robots"]:
            t = totals.setdefault(r["id"], [0, 0, 0])
            t[0] += sum(r["delivered"])
            t[1] += sum(r["skipped_collision"])
            t[2] += sum(r["lost_occlusion"])
    sc = doc["scenario"]
    delay, iterations = int(sc["cell"]["tracker"]["delay_iterations"]), int(sc["iterations"])
    if delay >= iterations:  # every reading arrives after the episode: nothing is wrong with
        check = (  # the layout
            f"cell.tracker.delay_iterations ({delay}) holds every reading past the last of the "
            f"{iterations} iterations"
        )
    else:
        check = "check cell.obstacles, the robots' bases and the poses region"
    return [
        f"robot '{rid}' delivered no reading in any episode ({skipped} poses skipped as "
        f"collisions, {hidden} hidden from the tracker): its rows show the uncalibrated model; "
        f"{check}"
        for rid, (got, skipped, hidden) in totals.items()
        if got == 0
    ]


def task_per_world(episodes: int, workers: int, address: str | None) -> bool:
    """Whether to run a task per world (every calibrator on one recording) rather than one
    per calibrator and world. It saves each row its world's simulation, but its tasks are as
    many times coarser as there are calibrators: only where the worlds still fill every
    worker, in even rounds or many of them. A cluster at `address` sets its own size, which
    is not known here: it keeps the fine tasks."""
    if address is not None or workers <= 1:
        return address is None
    return episodes % workers == 0 or episodes >= 3 * workers


def _picklable(source: Path | Mapping[str, Any]) -> str | dict:
    """What a worker loads: an absolute path (a Ray worker need not share our cwd)."""
    return dict(source) if isinstance(source, Mapping) else str(Path(source).resolve())


def output_dir(req: RunRequest, scenario_name: str) -> Path:
    if req.out_dir is not None:
        return req.out_dir
    return Path("runs") / scenario_name


def write_results(doc: dict, out_dir: Path) -> Path:
    """Atomic write: results.json appears only when complete."""
    final = out_dir / "results.json"
    tmp = out_dir / f".results.json.{os.getpid()}.tmp"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(doc, indent=1), encoding="utf-8")
        tmp.replace(final)
    except OSError as exc:  # a full disk, a folder gone: one line, not a traceback
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ConfigError(out_dir, "--out", f"cannot write results.json: {exc}") from None
    return final
