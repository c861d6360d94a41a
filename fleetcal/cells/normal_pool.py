"""A generator's standard normals for many iterations in one draw, handed out one block at a
time: the same stream (numpy fills an array in order), at one generator call per chunk
instead of one per iteration. For streams that draw nothing but normals of one size."""

from __future__ import annotations

import numpy as np

CHUNK = 32  # takes per draw unless the owner knows how many it will need
MAX_CHUNK = 128  # the most takes one draw reads ahead (memory of a long episode's pool)


class NormalPool:
    """Standard normals of `shape` per take(), drawn `chunk` takes at a time from `rng`.

    Bitwise the draws of rng.standard_normal(shape) one after the other, as long as nothing
    else draws from rng: the pool reads ahead, so the generator's state runs up to a chunk in
    front of what has been taken."""

    def __init__(
        self, rng: np.random.Generator, shape: tuple[int, ...], chunk: int = CHUNK
    ) -> None:
        """chunk: takes per draw (an episode's iteration count draws it once, without the
        unused tail a fixed chunk leaves; at most MAX_CHUNK)."""
        self.rng = rng
        self.shape = tuple(int(s) for s in shape)
        self.chunk = min(max(int(chunk), 1), MAX_CHUNK)
        self._block = np.empty((0, *self.shape))
        self._next = 0

    def take(self) -> np.ndarray:
        """The next block (shape), a read-only view: its callers only read it."""
        if self._next >= len(self._block):
            self._block = self.rng.standard_normal((self.chunk, *self.shape))
            self._block.flags.writeable = False
            self._next = 0
        out = self._block[self._next]
        self._next += 1
        return out
