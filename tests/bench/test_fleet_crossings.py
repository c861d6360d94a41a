"""Both fleet benchmarks time their crossings alike: about 20 a second fleet-wide, each robot
once, and never two in a cell within a second, so a decision never waits for a cell's slot
(a 20-robot sharded row once measured p50 300 ms of such waiting)."""

from collections import defaultdict
from itertools import pairwise

import pytest

from fleetcal.bench.fleet import crossings, warm_up_s
from fleetcal.bench.fleet_shards import _plan


def _cells(n: int, size: int = 10) -> list[list[str]]:
    return [[f"c{c}r{i}" for i in range(size) if c * size + i < n] for c in range(-(-n // size))]


@pytest.mark.parametrize("duration_s", [4.0, 10.0])
@pytest.mark.parametrize("n", [1, 11, 12, 20, 21, 31, 55, 157, 200, 2000])
def test_no_cell_sees_two_crossings_within_a_second(n: int, duration_s: float) -> None:
    cross = crossings(_cells(n), 10, duration_s)
    assert cross and len(cross) <= n
    per_cell = defaultdict(list)
    for robot, t in cross.items():
        per_cell[robot.split("r")[0]].append(t)
    for times in per_cell.values():
        times.sort()
        assert all(b - a >= 1.0 - 1e-9 for a, b in pairwise(times))
    times = sorted(cross.values())
    assert times[0] >= 1.0 + warm_up_s(n)
    assert len(times) <= 20 * (duration_s - 1.0)  # about 20 a second


def test_the_sharded_plan_uses_the_same_crossings() -> None:
    per_shard, cross = _plan(20, 2, 10, 4.0)
    cells = [ids for shard in per_shard for ids in shard.values()]
    assert sorted(r for ids in cells for r in ids) == sorted(
        f"c{c:05d}r{i:02d}" for c in range(2) for i in range(10)
    )
    assert len(cross) == 4  # two cells, one crossing a second each over 2.5 s
    assert cross == crossings([ids for shard in per_shard for ids in shard.values()], 10, 4.0)
