"""Recorded worlds kept between the runs of one process, for callers that score one row at a
time on the same seeds: `fleetcal tune` runs each grid point as a trial of its own, and Tune
hands a scenario's trials one after another to the actors it reuses, so every trial after
an actor's first reads the worlds that first one simulated instead of simulating them again.

A row reads a recording bitwise as it reads a live simulation (recorded_world.py), so a
cached world changes no score. The worlds are kept without their twins (RecordedWorld.release:
a 4-arm world then takes about 0.6 MB instead of 9.7 MB), so they serve rows without closing
scores, as the suite records them. Keyed by the scenario file's path and content digest and
the episode: an edited scenario file is simulated anew, a robot file it names is taken as it
was when first read (within one tune run, as every other file of it).
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

from fleetcal.cells.errors import UnbuildableWorldError
from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario
from fleetcal.experiments.recorded_world import RecordedWorld

# A world that cannot be built is kept as its reason, so every row skips it alike.
Recorded = tuple[LoadedScenario, RecordedWorld | str]


class WorldCache:
    """The last `capacity` worlds asked for, least recently used out first."""

    def __init__(self, capacity: int = 64) -> None:
        self.capacity = max(int(capacity), 1)
        self._worlds: OrderedDict[tuple[str, str, int], Recorded] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._worlds)

    def fit(self, count: int) -> None:
        """Hold at least `count` worlds: a caller cycling through more seeds than it holds
        would miss on every one of them."""
        self.capacity = max(self.capacity, int(count))

    def get(self, path: Path, digest: str, episode: int) -> Recorded:
        """The scenario at path (file content `digest`) loaded, and its episode recorded
        (or why it cannot be built)."""
        key = (str(Path(path).resolve()), digest, int(episode))
        hit = self._worlds.get(key)
        if hit is not None:
            self._worlds.move_to_end(key)
            self.hits += 1
            return hit
        self.misses += 1
        loaded = load_scenario(path)
        try:
            world: RecordedWorld | str = RecordedWorld(loaded, episode)
            world.release()
        except UnbuildableWorldError as exc:
            world = str(exc)
        self._worlds[key] = (loaded, world)
        while len(self._worlds) > self.capacity:
            self._worlds.popitem(last=False)
        return loaded, world
