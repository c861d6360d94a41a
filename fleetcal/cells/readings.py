"""Auxiliary readings: what calibrators and policies are told about temperature and payload.

A reading is not the truth. The temperature sensor sits at one place (the motor of joint 2),
lags it with a first-order time constant, carries a fixed calibration bias and per-reading
noise. The payload an operator declares is the scenario's figure; the true mass differs by a
relative error and its centre of mass is off the declared point. The exact values stay in the
twin, in state() and in scoring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class TemperatureSensor:
    """reading = lagged(T at the sensor) + bias + N(0, noise^2); the lag integrates exactly."""

    lag_s: float
    bias_K: float
    noise_K: float
    lagged_K: float = 0.0

    def read(self, true_K: float, dt_s: float, z: float) -> float:
        """Advance the lag by dt towards true_K and read with the standard normal z."""
        if self.lag_s > 0:
            self.lagged_K = true_K + (self.lagged_K - true_K) * math.exp(-dt_s / self.lag_s)
        else:
            self.lagged_K = true_K
        return self.lagged_K + self.bias_K + self.noise_K * z


@dataclass(frozen=True)
class PayloadTruth:
    """True payload = declared x (1 + mass_error), centre of mass at the declared point + offset."""

    mass_error: float
    com_offset_m: np.ndarray  # (3,) in the flange frame

    def true_mass(self, declared_kg: np.ndarray) -> np.ndarray:
        return np.asarray(declared_kg, float) * (1.0 + self.mass_error)


class SensorBank:
    """One TemperatureSensor per arm, read all at once: the same lag, bias and noise formulas
    in the same floating-point order, so each reading is bitwise TemperatureSensor.read's.
    lagged_K is live state (a cell's front pass advances it in place): copy it to keep it."""

    def __init__(self, lag_s: float, bias_K: np.ndarray, noise_K: float, dt_s: float) -> None:
        self.lag_s = float(lag_s)
        self.decay = math.exp(-dt_s / self.lag_s) if self.lag_s > 0 else 0.0
        self.bias_K = np.asarray(bias_K, float)
        self.noise_K = float(noise_K)
        self.lagged_K = np.zeros(len(self.bias_K))

    def read(self, true_K: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Advance every lag one step towards true_K (A,) and read with standard normals z."""
        if self.lag_s > 0:
            self.lagged_K = true_K + (self.lagged_K - true_K) * self.decay
        else:
            self.lagged_K = np.array(true_K, float)
        return self.lagged_K + self.bias_K + self.noise_K * z

    def lag_arguments(self) -> tuple:
        """What front_pass's read takes: lagging or not, the decay, biases, noise, and the
        lagged state it advances in place."""
        return (self.lag_s > 0, self.decay, self.bias_K, self.noise_K, self.lagged_K)
