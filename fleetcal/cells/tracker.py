"""Laser-tracker measurement model: what the calibrator actually gets to see.

Noise is split along the line of sight (radial, from the interferometer/ADM) and across it
(transverse, from the angle encoders) and grows with distance; rare outliers are gross errors;
dropouts lose a point; delay hands a batch over some iterations late.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.twin_kernels import tracker_noise


@dataclass(frozen=True)
class TrackerSpec:
    """Leica-class defaults: 5 um radial, 10 um transverse at 2.5 m, +6 um per metre."""

    position: tuple[float, float, float] = (2.5, 0.0, 1.0)
    radial_um: float = 5.0
    transverse_um: float = 10.0
    growth_um_per_m: float = 6.0
    reference_distance_m: float = 2.5
    outlier_rate: float = 0.001
    outlier_min_mm: float = 0.5
    outlier_max_mm: float = 5.0
    dropout_rate: float = 0.0
    delay_iterations: int = 0


@dataclass
class TrackerReading:
    """Measured points (..., N, 3) in the tracker/world frame; `valid` marks delivered ones."""

    points: np.ndarray
    valid: np.ndarray


class TrackerModel:
    """Draws a fixed number of random numbers per point whatever the conditions (paired runs)."""

    def __init__(self, spec: TrackerSpec) -> None:
        self.spec = spec
        self.origin = np.asarray(spec.position, float)

    def measure(
        self,
        true_points: np.ndarray,
        rng: np.random.Generator,
        noise_factor: float | np.ndarray = 1.0,
        extra_dropout: float | np.ndarray = 0.0,
        extra_outlier_rate: float | np.ndarray = 0.0,
    ) -> TrackerReading:
        s = self.spec
        shape = true_points.shape[:-1]
        z, u, out_dir, out_mag = self.draws(shape, rng)
        tp = np.ascontiguousarray(true_points, dtype=float)

        def per_point(v: float | np.ndarray) -> np.ndarray:
            full = np.empty(shape)
            full[...] = v
            return full.reshape(-1)

        points, valid = tracker_noise(
            tp.reshape(-1, 3),
            z.reshape(-1, 3),
            u[0].reshape(-1),
            u[1].reshape(-1),
            out_dir.reshape(-1, 3),
            out_mag.reshape(-1),
            per_point(noise_factor),
            per_point(s.dropout_rate + np.asarray(extra_dropout)),
            per_point(s.outlier_rate + np.asarray(extra_outlier_rate)),
            self.origin,
            float(s.radial_um),
            float(s.transverse_um),
            float(s.growth_um_per_m),
            float(s.reference_distance_m),
        )
        return TrackerReading(points.reshape(tp.shape), valid.reshape(shape))

    def draws(
        self, shape: tuple[int, ...], rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The random numbers of readings of `shape` points, in the stream's order: noise
        normals (*shape, 3), dropout then outlier uniforms (2, *shape), outlier directions
        (*shape, 3) and magnitudes in metres (*shape). A cell's step makes the same numbers
        inside its readings kernel (raw_draws.tracker_draws); this is their reference."""
        s = self.spec
        z = rng.standard_normal((*shape, 3))
        u = rng.random((2, *shape))
        out_dir = rng.standard_normal((*shape, 3))
        out_mag = rng.uniform(s.outlier_min_mm, s.outlier_max_mm, shape) * 1e-3
        return z, u, out_dir, out_mag


class DelayLine:
    """Delivers each reading `delay` iterations after it was taken, oldest first."""

    def __init__(self) -> None:
        self._queue: list[tuple[int, int, object]] = []
        self._count = 0

    def push(self, iteration: int, delay: int, item: object) -> None:
        self._queue.append((iteration + max(int(delay), 0), self._count, item))
        self._count += 1

    def __len__(self) -> int:
        """Readings still waiting."""
        return len(self._queue)

    def pop_ready(self, iteration: int) -> list[object]:
        q = self._queue
        if len(q) == 1 and q[0][0] <= iteration:  # the usual case: no delay, one reading
            self._queue = []
            return [q[0][2]]
        ready = sorted((e for e in q if e[0] <= iteration), key=lambda e: e[:2])
        self._queue = [e for e in q if e[0] > iteration]
        return [e[2] for e in ready]
