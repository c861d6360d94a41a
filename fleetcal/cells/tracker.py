"""Laser-tracker measurement model: what the calibrator actually gets to see.

Noise is split along the line of sight (radial, from the interferometer/ADM) and across it
(transverse, from the angle encoders) and grows with distance; rare outliers are gross errors;
dropouts lose a point; delay hands a batch over some iterations late.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    def sigmas(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.spec
        dist = np.linalg.norm(points - self.origin, axis=-1)
        extra = s.growth_um_per_m * (dist - s.reference_distance_m)
        radial = np.maximum(s.radial_um + extra, 0.5 * s.radial_um) * 1e-6
        transverse = np.maximum(s.transverse_um + extra, 0.5 * s.transverse_um) * 1e-6
        return radial, transverse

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
        z = rng.standard_normal((*shape, 3))
        u_drop = rng.random(shape)
        u_out = rng.random(shape)
        out_dir = rng.standard_normal((*shape, 3))
        out_mag = rng.uniform(s.outlier_min_mm, s.outlier_max_mm, shape) * 1e-3

        los = true_points - self.origin
        dist = np.maximum(np.linalg.norm(los, axis=-1, keepdims=True), 1e-9)
        e_r = los / dist
        # Two unit vectors across the line of sight.
        helper = np.where(np.abs(e_r[..., 2:3]) < 0.9, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
        e_1 = _cross(e_r, helper)
        e_1 /= np.linalg.norm(e_1, axis=-1, keepdims=True)
        e_2 = _cross(e_r, e_1)
        sr, st = self.sigmas(true_points)
        nf = np.asarray(noise_factor, float)[..., None] if np.ndim(noise_factor) else noise_factor
        noise = (
            z[..., :1] * sr[..., None] * e_r
            + z[..., 1:2] * st[..., None] * e_1
            + z[..., 2:3] * st[..., None] * e_2
        ) * nf
        out_dir /= np.maximum(np.linalg.norm(out_dir, axis=-1, keepdims=True), 1e-12)
        outlier = u_out < (s.outlier_rate + np.asarray(extra_outlier_rate))
        gross = np.where(outlier[..., None], out_dir * out_mag[..., None], 0.0)
        valid = u_drop >= (s.dropout_rate + np.asarray(extra_dropout))
        return TrackerReading(true_points + noise + gross, valid)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """np.cross on the last axis, same arithmetic, without its axis juggling."""
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0], -1)


class DelayLine:
    """Delivers each reading `delay` iterations after it was taken, oldest first."""

    def __init__(self) -> None:
        self._queue: list[tuple[int, int, object]] = []
        self._count = 0

    def push(self, iteration: int, delay: int, item: object) -> None:
        self._queue.append((iteration + max(int(delay), 0), self._count, item))
        self._count += 1

    def pop_ready(self, iteration: int) -> list[object]:
        ready = sorted(e for e in self._queue if e[0] <= iteration)
        self._queue = [e for e in self._queue if e[0] > iteration]
        return [e[2] for e in ready]
