"""Non-geometric truth processes of one arm. Each states the distribution it draws from.

They are deliberately small and composable: the cell simulation owns one of each per arm (the
ambient temperature is one per cell) and steps them once per calibration iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fleetcal.cells.robot import N_JOINTS

ARCMIN = np.deg2rad(1.0 / 60.0)


@dataclass
class JointCompliance:
    """Elastic transmission: link angle = encoder angle - tau / k.

    tau is MuJoCo's holding torque (gravity at rest, inverse dynamics when moving) with the
    current payload. Stiffness per arm is drawn once: k_j = k_nominal_j * U(1 - spread, 1 + spread).
    """

    stiffness: np.ndarray  # (6,) Nm/rad
    enabled: bool = True

    @staticmethod
    def draw(
        nominal: np.ndarray,
        scale: float,
        spread: float,
        rng: np.random.Generator,
        enabled: bool = True,
    ) -> JointCompliance:
        k = np.asarray(nominal, float) * scale * rng.uniform(1 - spread, 1 + spread, N_JOINTS)
        return JointCompliance(k, enabled)

    def deflection(self, torque: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return np.zeros_like(torque)
        return -torque / self.stiffness


@dataclass
class Backlash:
    """Gear dead band b_j ~ U(min, max) per joint; the link rests on the side gravity pushes it.

    Offset = -sign(tau) * b / 2. Wear grows b (see Wear).
    """

    band: np.ndarray  # (6,) rad
    enabled: bool = True

    @staticmethod
    def draw(
        min_arcmin: float, max_arcmin: float, rng: np.random.Generator, enabled: bool = True
    ) -> Backlash:
        return Backlash(rng.uniform(min_arcmin, max_arcmin, N_JOINTS) * ARCMIN, enabled)

    def offset(self, torque: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return np.zeros_like(torque)
        return -np.sign(torque) * self.band / 2.0


@dataclass
class FirstOrderTemperature:
    """dT/dt = (target - T) / tau, integrated exactly over each step (no RNG)."""

    tau_s: float
    value_K: float = 0.0
    target_K: float = 0.0

    def step(self, dt_s: float) -> float:
        self.value_K = self.target_K + (self.value_K - self.target_K) * math.exp(-dt_s / self.tau_s)
        return self.value_K


@dataclass
class ThermalExpansion:
    """Links grow by alpha * L * dT with dT = ambient (shared by the cell) + motor (this arm).

    The motor part heats towards `motor_rise_K` while the arm works (first order, tau drawn
    U(tau_min, tau_max) per arm); the ambient part is driven by the cell's disturbances.
    """

    alpha_per_K: float
    motor: FirstOrderTemperature
    enabled: bool = True

    @staticmethod
    def draw(
        alpha_per_K: float,
        motor_rise_K: float,
        tau_min_s: float,
        tau_max_s: float,
        rng: np.random.Generator,
        enabled: bool = True,
    ) -> ThermalExpansion:
        tau = rng.uniform(tau_min_s, tau_max_s)
        return ThermalExpansion(alpha_per_K, FirstOrderTemperature(tau, 0.0, motor_rise_K), enabled)

    def length_scale(self, ambient_K: float) -> float:
        if not self.enabled:
            return 1.0
        return 1.0 + self.alpha_per_K * (ambient_K + self.motor.value_K)


@dataclass
class Wear:
    """Slow drift: joint offsets random-walk with sigma_offset per sqrt(hour);
    the backlash band grows linearly by growth_arcmin per hour. Draws 6 normals per step."""

    offset_sigma_rad_per_sqrt_h: float
    backlash_growth_rad_per_h: float
    enabled: bool = True
    offset_drift: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))

    def step(self, dt_s: float, backlash: Backlash, rng: np.random.Generator) -> None:
        self.apply(dt_s, backlash, rng.standard_normal(N_JOINTS))  # always drawn: aligned

    def apply(self, dt_s: float, backlash: Backlash, steps: np.ndarray) -> None:
        """step() with its 6 normals given (a cell draws every arm's at once)."""
        if not self.enabled:
            return
        hours = dt_s / 3600.0
        self.offset_drift += steps * self.offset_sigma_rad_per_sqrt_h * math.sqrt(hours)
        backlash.band = backlash.band + self.backlash_growth_rad_per_h * hours


@dataclass
class RepeatabilityNoise:
    """Pose-to-pose scatter of the real arm: per-axis N(0, (RP / 3.6)^2) on the tool point."""

    sigma_m: float

    def sample(self, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal((*shape, 3)) * self.sigma_m
