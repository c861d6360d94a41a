"""The pooled normals of a cell's iteration are its streams' draws one iteration at a time,
bitwise, across chunk boundaries and in a whole simulation."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.normal_pool import CHUNK, MAX_CHUNK, NormalPool

POOLS = (
    "_wear_normals",
    "_registration_normals",
    "_repeatability_normals",
    "_reading_normals",
    "_air_normals",
)


class _OneCallPerIteration:
    """The way before the pools: one generator call per take."""

    def __init__(self, pool: NormalPool) -> None:
        self.rng, self.shape = pool.rng, pool.shape

    def take(self) -> np.ndarray:
        return self.rng.standard_normal(self.shape)


@pytest.mark.parametrize("chunk", [1, 7, CHUNK, 10 * MAX_CHUNK])
@pytest.mark.parametrize("shape", [(6,), (1,), (4, 6), (2, 3, 8, 3), (2, 1, 0, 3)])
def test_takes_are_the_draws_one_at_a_time(shape: tuple[int, ...], chunk: int) -> None:
    pool = NormalPool(np.random.default_rng(3), shape, chunk)
    assert pool.chunk == min(chunk, MAX_CHUNK)
    plain = np.random.default_rng(3)
    for _ in range(2 * pool.chunk + 3):
        got = pool.take()
        assert got.shape == shape
        assert got.tobytes() == plain.standard_normal(shape).tobytes()


def test_a_take_cannot_be_written_into() -> None:
    block = NormalPool(np.random.default_rng(0), (3,)).take()
    with pytest.raises(ValueError):
        block[0] = 1.0


def test_a_simulation_reads_the_same_with_and_without_pools() -> None:
    steps = 15  # past the pools' chunk of one episode of 6 iterations, twice
    pooled = CellSimulation(grid_cell(2, iterations=6), 0)
    plain = CellSimulation(grid_cell(2, iterations=6), 0)
    assert pooled._wear_normals.chunk == 6
    for name in POOLS:
        setattr(plain, name, _OneCallPerIteration(getattr(plain, name)))
    for _ in range(steps):
        a, b = pooled.step(), plain.step()
        for x, y in zip(a.fresh, b.fresh, strict=True):
            assert np.asarray(x).tobytes() == np.asarray(y).tobytes()
        assert a.validation_truth.tobytes() == b.validation_truth.tobytes()
        assert a.temperature_reading_K.tobytes() == b.temperature_reading_K.tobytes()
        assert a.air_temperature_reading_K == b.air_temperature_reading_K
