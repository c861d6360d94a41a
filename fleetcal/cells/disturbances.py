"""The scenario's disturbance list turned into per-iteration conditions (pure, no RNG).

Shared disturbances (ambient temperature, floor vibration, bursts, sensor dropouts,
communication delay) hit every arm named, `all` by default; payload changes and joint faults
hit the arms they name. Conditions are what the cell simulation applies this iteration.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from fleetcal.cells.scenario_schema import Disturbance


@dataclass
class Conditions:
    """Per-arm conditions for one iteration (arrays of length A)."""

    ambient_target_K: float
    payload_kg: np.ndarray
    dropout: np.ndarray
    vibration_m: np.ndarray
    delay: np.ndarray
    noise_factor: np.ndarray
    outlier_rate: np.ndarray
    fault_rad: np.ndarray  # (A, 6) encoder offset steps currently in force

    @cached_property
    def delayed(self) -> bool:
        """Whether any arm's readings are held back (conditions are read-only: kept)."""
        return bool(np.any(self.delay > 0))


def _active(d: Disturbance, k: int) -> bool:
    """A window [start, start + duration); duration 0 means 'from start on'."""
    return k >= d.start and (d.duration == 0 or k < d.start + d.duration)


class DisturbanceSchedule:
    def __init__(
        self, disturbances: list[Disturbance], robot_ids: list[str], base_payload_kg: np.ndarray
    ) -> None:
        self.items = disturbances
        self.ids = robot_ids
        self.base_payload = np.asarray(base_payload_kg, float)
        self._memo: dict[tuple[bool, ...], Conditions] = {}

    def _mask(self, d: Disturbance) -> np.ndarray:
        if d.robots == "all":
            return np.ones(len(self.ids), dtype=bool)
        return np.array([r in d.robots for r in self.ids])

    def at(self, k: int) -> Conditions:
        """Conditions at iteration k. They only change when a disturbance starts or ends, so
        they are memoised on the set of active disturbances: treat the result as read-only."""
        key = tuple(_active(d, k) for d in self.items)
        cond = self._memo.get(key)
        if cond is None:
            cond = self._memo[key] = self._build(k)
        return cond

    def _build(self, k: int) -> Conditions:
        A = len(self.ids)
        c = Conditions(
            0.0,
            self.base_payload.copy(),
            np.zeros(A),
            np.zeros(A),
            np.zeros(A, dtype=int),
            np.ones(A),
            np.zeros(A),
            np.zeros((A, 6)),
        )
        for d in self.items:
            if not _active(d, k):
                continue
            m = self._mask(d)
            if d.type == "thermal_ramp":
                c.ambient_target_K += d.delta_K
            elif d.type == "payload_change":
                c.payload_kg[m] = d.payload_kg
            elif d.type == "sensor_dropout":
                c.dropout[m] = np.maximum(c.dropout[m], d.dropout_rate)
            elif d.type == "joint_fault":
                c.fault_rad[m, d.joint - 1] += np.deg2rad(d.offset_deg)
            elif d.type == "vibration":
                c.vibration_m[m] = np.hypot(c.vibration_m[m], d.amplitude_um * 1e-6)
            elif d.type == "comm_delay":
                c.delay[m] = np.maximum(c.delay[m], d.delay_iterations)
            elif d.type == "burst":
                c.noise_factor[m] = np.maximum(c.noise_factor[m], d.noise_factor)
                c.outlier_rate[m] = np.maximum(c.outlier_rate[m], d.outlier_rate)
                c.vibration_m[m] = np.hypot(c.vibration_m[m], d.amplitude_um * 1e-6)
        return c

    def events(self) -> list[tuple[int, int, str]]:
        """(start, end, label) of each disturbance, end exclusive (for recovery metrics)."""
        return [(d.start, d.start + max(d.duration, 1), d.type) for d in self.items]
