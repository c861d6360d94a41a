"""An episode's random streams, seeded as numpy seeds them and in one compiled call.

Every episode spawns a dozen streams from its SeedSequence. numpy hashes each child's
entropy into its pool and the pool into the PCG64 state in Python-level loops: about 20 us
a stream, a tenth of a one-arm reset. `spawned_generators` runs the same hash (O'Neill's
seed_seq, as numpy's SeedSequence has it: pool of four 32-bit words, mix_entropy, then
generate_state) for all of them in one kernel and hands each PCG64 its words. The streams
are bitwise the ones `default_rng(seed_sequence.spawn(n)[i])` gives (tests compare every
draw). Each generator's `seed_seq` is a `SpawnedSeed` that answers what a SeedSequence
answers: spawning from it, or any other state request, builds the real one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba as nb
import numpy as np
from numpy.random.bit_generator import ISpawnableSeedSequence

POOL_SIZE = 4
_MASK = np.uint64(0xFFFFFFFF)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_MULT_L = np.uint64(0xCA01F9DD)
_MIX_MULT_R = np.uint64(0x4973F715)
_XSHIFT = np.uint64(16)


def entropy_words(value: int | Sequence[int]) -> list[int]:
    """numpy's 32-bit words of a seed's entropy or spawn key: a non-negative int as its
    little-endian words (0 as one word), a sequence as its elements' words back to back."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        n = int(value)
        if 0 <= n <= 0xFFFFFFFF:
            return [n]
        if n < 0:
            raise ValueError(f"seed entropy must be non-negative, got {n}")
        words = []
        while n > 0:
            words.append(n & 0xFFFFFFFF)
            n >>= 32
        return words
    return [w for v in value for w in entropy_words(v)]


@nb.njit(cache=True, nogil=True)
def _hashmix(value, h):
    """(hashed value, next multiplier): seed_seq's hashmix on uint32 values held in uint64."""
    value = (value ^ h) & _MASK
    h = (h * _MULT_A) & _MASK
    value = (value * h) & _MASK
    return value ^ (value >> _XSHIFT), h


@nb.njit(cache=True, nogil=True)
def _mix(x, y):
    r = ((_MIX_MULT_L * x) - (_MIX_MULT_R * y)) & _MASK
    return r ^ (r >> _XSHIFT)


@nb.njit(cache=True, nogil=True)
def pcg64_words(words: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(n, 4) uint64: generate_state(4, uint64) of the pools of n entropy arrays, row r
    being words[r, :lengths[r]] (assembled as SeedSequence.get_assembled_entropy does)."""
    n = words.shape[0]
    out = np.empty((n, 4), dtype=np.uint64)
    pool = np.empty(POOL_SIZE, dtype=np.uint64)
    for r in range(n):
        length = lengths[r]
        h = _INIT_A
        for i in range(POOL_SIZE):
            pool[i], h = _hashmix(words[r, i] if i < length else np.uint64(0), h)
        for i_src in range(POOL_SIZE):
            for i_dst in range(POOL_SIZE):
                if i_src != i_dst:
                    mixed, h = _hashmix(pool[i_src], h)
                    pool[i_dst] = _mix(pool[i_dst], mixed)
        for i_src in range(POOL_SIZE, length):
            for i_dst in range(POOL_SIZE):
                mixed, h = _hashmix(words[r, i_src], h)
                pool[i_dst] = _mix(pool[i_dst], mixed)
        hb = _INIT_B
        for j in range(4):
            low = np.uint64(0)
            for half in range(2):
                v = pool[(2 * j + half) % POOL_SIZE] ^ hb
                hb = (hb * _MULT_B) & _MASK
                v = (v * hb) & _MASK
                v ^= v >> _XSHIFT
                if half == 0:
                    low = v
                else:
                    out[r, j] = low | (v << np.uint64(32))
    return out


class SpawnedSeed(ISpawnableSeedSequence):
    """The SeedSequence(entropy, spawn_key=spawn_key) a stream was seeded from, its PCG64
    words already known. Anything else asked of it (spawn, other state sizes, pickling)
    goes to the real SeedSequence, built once on first need."""

    def __init__(self, entropy: int, spawn_key: tuple[int, ...], words: np.ndarray) -> None:
        self.entropy = entropy
        self.spawn_key = spawn_key
        self._words = words
        self._real: np.random.SeedSequence | None = None

    def real(self) -> np.random.SeedSequence:
        if self._real is None:
            self._real = np.random.SeedSequence(self.entropy, spawn_key=self.spawn_key)
        return self._real

    def generate_state(self, n_words: int, dtype=np.uint32) -> np.ndarray:
        if n_words == 4 and np.dtype(dtype) == np.uint64:
            return self._words.copy()
        return self.real().generate_state(n_words, dtype)

    def spawn(self, n_children: int) -> list[np.random.SeedSequence]:
        return self.real().spawn(n_children)

    def __getattr__(self, name: str):
        """pool, pool_size, n_children_spawned, state...: the real SeedSequence's."""
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.real(), name)

    def __reduce__(self):
        return (_seed_sequence, (self.entropy, self.spawn_key, self.real().n_children_spawned))

    def __repr__(self) -> str:
        return f"SpawnedSeed(entropy={self.entropy!r}, spawn_key={self.spawn_key!r})"


def _seed_sequence(entropy: int, spawn_key: tuple, n_children_spawned: int):
    return np.random.SeedSequence(
        entropy, spawn_key=spawn_key, n_children_spawned=n_children_spawned
    )


def seeded_generators(entropy: int, spawn_keys: Sequence[tuple[int, ...]]) -> list:
    """default_rng(SeedSequence(entropy, spawn_key=key)) for every key, bitwise, hashed in
    one compiled call (entropy other than a non-negative int: numpy's own path)."""
    if not isinstance(entropy, (int, np.integer)) or isinstance(entropy, bool) or entropy < 0:
        return [np.random.default_rng(np.random.SeedSequence(entropy, spawn_key=tuple(k)))
                for k in spawn_keys]  # fmt: skip
    run = entropy_words(entropy)
    padded = run + [0] * (POOL_SIZE - len(run))  # with a spawn key the pool is filled first
    rows = [(padded if spawn and len(run) < POOL_SIZE else run) + spawn
            for spawn in map(entropy_words, spawn_keys)]  # fmt: skip
    width = max(map(len, rows), default=1)
    lengths = np.array([len(r) for r in rows], dtype=np.int64)
    words = np.array([r + [0] * (width - len(r)) for r in rows], dtype=np.uint64)
    states = pcg64_words(words, lengths)
    return [
        np.random.Generator(np.random.PCG64(SpawnedSeed(entropy, tuple(key), states[r])))
        for r, key in enumerate(spawn_keys)
    ]


def spawned_generators(entropy: int, spawn_key: tuple[int, ...], count: int) -> list:
    """[default_rng(s) for s in SeedSequence(entropy, spawn_key=spawn_key).spawn(count)],
    bitwise."""
    return seeded_generators(entropy, [(*spawn_key, i) for i in range(count)])


__all__ = ["SpawnedSeed", "entropy_words", "pcg64_words", "seeded_generators", "spawned_generators"]
