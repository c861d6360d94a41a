"""seed_streams: the episode's streams are numpy's own, bitwise, from one compiled hash."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import AIR_KEY, STREAMS, CellSimulation
from fleetcal.cells.seed_streams import entropy_words, seeded_generators, spawned_generators


def _cases() -> list[tuple[int, tuple[int, ...]]]:
    """Entropies of one to seven words and spawn keys from empty to past the pool's size."""
    rng = np.random.default_rng(5)
    cases = [(0, ()), (0, (0,)), (11, (5,)), (2**32 - 1, (7,)), (2**32, (1,)),
             (2**63 - 1, (2**32, 3)), (2**200 + 9, ()), (5, (1, 2, 3, 4, 5, 6))]  # fmt: skip
    for _ in range(300):
        entropy = int(rng.integers(0, 2**62)) << int(rng.integers(0, 80))
        key = tuple(int(v) << int(rng.integers(0, 40)) for v in rng.integers(0, 2**31, 4))
        cases.append((entropy, key[: int(rng.integers(0, 5))]))
    return cases


@pytest.mark.parametrize("count", [1, 3])
def test_spawned_streams_are_numpys(count: int) -> None:
    for entropy, key in _cases():
        children = np.random.SeedSequence(entropy, spawn_key=key).spawn(count)
        ours = spawned_generators(entropy, key, count)
        for ref, got in zip(map(np.random.default_rng, children), ours, strict=True):
            assert got.bit_generator.state == ref.bit_generator.state, (entropy, key)
            assert np.array_equal(got.standard_normal(5), ref.standard_normal(5))


def test_a_stream_answers_as_its_seed_sequence() -> None:
    """Spawning from a stream, other state sizes and pickling go to the real SeedSequence."""
    ref = np.random.default_rng(np.random.SeedSequence(17, spawn_key=(4, 2)))
    (got,) = seeded_generators(17, [(4, 2)])
    assert got.spawn(2)[1].random() == ref.spawn(2)[1].random()
    seq, ref_seq = got.bit_generator.seed_seq, ref.bit_generator.seed_seq
    assert np.array_equal(seq.generate_state(7), ref_seq.generate_state(7))
    assert (seq.entropy, seq.spawn_key) == (17, (4, 2))
    assert np.array_equal(seq.pool, ref_seq.pool) and seq.pool_size == ref_seq.pool_size
    assert seq.n_children_spawned == ref_seq.n_children_spawned == 2
    back = pickle.loads(pickle.dumps(got))
    assert back.random() == got.random() == ref.random()
    assert isinstance(back.bit_generator.seed_seq, np.random.SeedSequence)


def test_entropy_words_are_little_endian_32_bit_words() -> None:
    assert entropy_words(0) == [0]
    assert entropy_words(2**32 + 7) == [7, 1]
    assert entropy_words((3, 2**32)) == [3, 0, 1]
    with pytest.raises(ValueError, match="non-negative"):
        entropy_words(-1)


def test_the_simulations_streams_are_the_episode_seeds_children() -> None:
    """Each named stream is seeded from seed.spawn(len(STREAMS))[i], the air's from the
    child (episode, AIR_KEY); the seed reports its streams as spawned."""
    loaded = grid_cell(2, iterations=3)
    sim = CellSimulation(loaded, episode=6, workspace=None)
    entropy = loaded.scenario.seed
    children = np.random.SeedSequence(entropy, spawn_key=(6,)).spawn(len(STREAMS))
    air = np.random.SeedSequence(entropy, spawn_key=(6, AIR_KEY))
    streams = [sim.rng[name] for name in STREAMS] + [sim._air_rng]
    for got, ref in zip(streams, [*children, air], strict=True):
        seq = got.bit_generator.seed_seq
        assert (seq.entropy, seq.spawn_key) == (ref.entropy, ref.spawn_key)
        assert np.random.PCG64(seq).state == np.random.PCG64(ref).state
    assert sim.seed.spawn_key == (6,) and sim.seed.n_children_spawned == len(STREAMS)
    first, second = sim.seed.spawn(1)[0], sim.seed.spawn(1)[0]  # one seed, moving on
    assert first.spawn_key != second.spawn_key and sim.seed.n_children_spawned == 13
