"""A stream's normals and uniforms made inside a kernel from its raw 64-bit words, bitwise
what numpy's Generator draws from the same words.

The tracker draws four arrays every iteration (TrackerModel.draws): four generator calls
and four arrays handed to the readings kernel, a fixed cost of some 15 us a step that does
not shrink with the arm count. `RawWords` reads the stream's PCG64 words ahead in chunks
(`BitGenerator.random_raw`, the words its draws are made of, in order) and the kernels
here turn them into numbers as numpy's distributions do: doubles as the top 53 bits of a
word, normals by numpy's ziggurat (random_standard_normal, its tables as numba carries
them), uniforms as low + (high - low) x double. Nothing else may draw from such a stream:
the generator runs up to a chunk ahead of what has been used.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba.np.random._constants import (
    fi_double,
    ki_double,
    wi_double,
    ziggurat_nor_inv_r,
    ziggurat_nor_r,
)

JIT = {"cache": True, "nogil": True, "fastmath": False}
CHUNK_STEPS = 32  # iterations of words read per refill
_MASK52 = np.uint64(0x000FFFFFFFFFFFFF)
_TO_DOUBLE = 1.0 / 9007199254740992.0


@nb.njit(**JIT)
def next_double(words, pos):
    """(double in [0, 1), next position), or (0.0, -1) once the words run out."""
    if pos < 0 or pos >= words.shape[0]:
        return 0.0, -1
    return float(words[pos] >> np.uint64(11)) * _TO_DOUBLE, pos + 1


@nb.njit(**JIT)
def standard_normal(words, pos):
    """numpy's random_standard_normal from the words at pos: (value, next position), or
    (0.0, -1) once the words run out."""
    while True:
        if pos < 0 or pos >= words.shape[0]:
            return 0.0, -1
        r = words[pos]
        pos += 1
        idx = np.int64(r & np.uint64(0xFF))
        r = r >> np.uint64(8)
        rabs = (r >> np.uint64(1)) & _MASK52
        x = float(rabs) * wi_double[idx]
        if r & np.uint64(1):
            x = -x
        if rabs < ki_double[idx]:
            return x, pos
        if idx == 0:
            while True:
                d, pos = next_double(words, pos)
                if pos < 0:
                    return 0.0, -1
                xx = -ziggurat_nor_inv_r * np.log1p(-d)
                d, pos = next_double(words, pos)
                if pos < 0:
                    return 0.0, -1
                yy = -np.log1p(-d)
                if yy + yy > xx * xx:
                    if (rabs >> np.uint64(8)) & np.uint64(1):
                        return -(ziggurat_nor_r + xx), pos
                    return ziggurat_nor_r + xx, pos
        else:
            d, pos = next_double(words, pos)
            if pos < 0:
                return 0.0, -1
            if (fi_double[idx - 1] - fi_double[idx]) * d + fi_double[idx] < np.exp(-0.5 * x * x):
                return x, pos


@nb.njit(**JIT)
def tracker_draws(words, pos, A, N, low_mm, high_mm):
    """TrackerModel.draws((A, N)) from the words at pos: noise normals (A, N, 3), dropout
    then outlier uniforms (2, A, N), outlier directions (A, N, 3), magnitudes in metres
    (A, N), and the next position (-1: the words ran out, draw again with more)."""
    z = np.empty((A, N, 3))
    u = np.empty((2, A, N))
    out_dir = np.empty((A, N, 3))
    out_mag = np.empty((A, N))
    span = high_mm - low_mm
    for a in range(A):
        for n in range(N):
            for i in range(3):
                z[a, n, i], pos = standard_normal(words, pos)
    for k in range(2):
        for a in range(A):
            for n in range(N):
                u[k, a, n], pos = next_double(words, pos)
    for a in range(A):
        for n in range(N):
            for i in range(3):
                out_dir[a, n, i], pos = standard_normal(words, pos)
    for a in range(A):
        for n in range(N):
            d, pos = next_double(words, pos)
            out_mag[a, n] = (low_mm + span * d) * 1e-3
    return z, u, out_dir, out_mag, pos


class RawWords:
    """A generator's raw words, read ahead: `words` from `pos` on are the stream's next."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.words = np.empty(0, dtype=np.uint64)
        self.pos = 0

    def ensure(self, count: int) -> None:
        """At least `count` unused words (a chunk of CHUNK_STEPS x count when refilled)."""
        if self.words.shape[0] - self.pos < count:
            more = self.rng.bit_generator.random_raw(CHUNK_STEPS * count)
            self.words = np.concatenate((self.words[self.pos :], more))
            self.pos = 0

    def refill(self) -> None:
        """More words after a draw ran out (a long run of ziggurat rejections)."""
        self.ensure(self.words.shape[0] - self.pos + 64)

    def call(self, kernel, need: int, *args) -> tuple:
        """kernel(words, pos, *args), whose last output is the words' next position (-1:
        they ran out), with at least `need` words, again with more until it has enough;
        its other outputs."""
        self.ensure(need)
        while True:
            *out, pos = kernel(self.words, self.pos, *args)
            if pos >= 0:
                self.pos = pos
                return tuple(out)
            self.refill()


__all__ = ["CHUNK_STEPS", "RawWords", "next_double", "standard_normal", "tracker_draws"]
