"""Every kernel a run's rows use compiled (or loaded from numba's cache) before the run's clock
starts: a fresh checkout's first run otherwise counted seconds of compilation in its episodes'
wall time and in its first updates' times (979 ms for one ekf_elastic update, under 1 ms
warm), which the results table compares across calibrators."""

from __future__ import annotations

import json

from fleetcal.cells.scenario_loader import LoadedScenario, with_overrides
from fleetcal.cells.scenario_schema import CalibratorEntry

#: iterations of the warm-up episode: enough for every update path a batch takes from its
#: second update on; paths a later disturbance opens still compile when it comes
WARM_UP_ITERATIONS = 3

_warm: set[str] = set()  # (world, row) pairs already warmed in this process

#: what does not shape a world's kernels: its counts, seeds, name, rows and outputs
_NOT_THE_WORLD = {"name", "seed", "episodes", "iterations", "calibrators", "output"}


def _world(loaded: LoadedScenario) -> str:
    """The world a row's kernels are compiled for: another cell (more arms, obstacles, a
    trajectory program) compiles kernels of its own, so it is warmed on its own."""
    sc = loaded.scenario.model_dump(mode="json", exclude=_NOT_THE_WORLD)
    return json.dumps([sc, [r.name for r in loaded.robots]], sort_keys=True, default=str)


def _key(world: str, entry: CalibratorEntry) -> str:
    return json.dumps([world, entry.kind, entry.options], sort_keys=True, default=str)


def warm_up(loaded: LoadedScenario, entries: list[CalibratorEntry], episode: int = 0) -> None:
    """Run each row not yet warmed in this process for this world on a short copy of the
    caller's episode, results discarded; the simulation's kernels are warmed with the first.
    A world that cannot be built warms nothing: the caller's own episode says so (or is
    skipped, as the suite and evaluate skip it)."""
    from fleetcal.cells.errors import UnbuildableWorldError
    from fleetcal.experiments.episode import run_episode
    from fleetcal.experiments.recorded_world import RecordedWorld

    world = _world(loaded)
    todo = {_key(world, e): e for e in entries if _key(world, e) not in _warm}
    if not todo:
        return
    short = with_overrides(loaded, iterations=min(WARM_UP_ITERATIONS, loaded.scenario.iterations))
    try:
        recorded = RecordedWorld(short, episode)
    except UnbuildableWorldError:
        return
    for key, entry in todo.items():
        run_episode(short, entry, episode, world=recorded)
        _warm.add(key)
    recorded.release()
