"""Truth effects that no calibration model holds (DESIGN.md "Effects no calibration model holds").

Each states its catalogue source and the distribution it draws from; docs/design.md's table
cites them. They are drawn from their own generator stream, so switching one off or scaling it
leaves every other draw of the episode unchanged (paired ablations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fleetcal.cells.effects import ARCMIN, FirstOrderTemperature
from fleetcal.cells.robot import N_JOINTS

# Harmonic Drive CSF/CSG catalogue, torsional stiffness table for ratio 1/50 (sizes 14-100):
# K1/K3 = 0.55, K2/K3 = 0.80 (CSF-32: 5.4, 7.8, 9.8 x 1e4 Nm/rad), and the limit torques T1, T2
# sit at a nearly size-independent torsion angle: T1/K1 = 5.4e-4 rad, (T2 - T1)/K2 = 1.0e-3 rad
# (CSF-32: T1 = 29 Nm, T2 = 108 Nm).
K1_OVER_K3 = 0.55
K2_OVER_K3 = 0.80
PHI1_RAD = 5.4e-4
PHI12_RAD = 1.013e-3
# Harmonic orders of the transmission error per output turn: 1x and 2x (spline run-out and
# eccentricity) and 2N (twice per wave-generator turn, N = gear ratio); share of the amplitude.
TE_SHARES = (0.5, 0.3, 0.2)


@dataclass
class TransmissionError:
    """Periodic kinematic error of each reducer: link angle += sum_h a_h sin(n_h q + phi_h).

    Catalogue transmission accuracy (the peak-to-peak over one output turn, Harmonic Drive
    CSF/CSG and Nabtesco RV: about 1 arcmin) sets the amplitudes: per joint the peak-to-peak
    is drawn U(0.5, 1) x accuracy, split over the orders (1, 2, 2N) in TE_SHARES; phases U(0, 2pi).
    """

    orders: np.ndarray  # (3,)
    amplitude: np.ndarray  # (6, 3) rad
    phase: np.ndarray  # (6, 3)
    enabled: bool = True

    @staticmethod
    def draw(
        accuracy_arcmin: float,
        gear_ratio: float,
        scale: float,
        rng: np.random.Generator,
        enabled: bool = True,
    ) -> TransmissionError:
        pp = rng.uniform(0.5, 1.0, N_JOINTS) * accuracy_arcmin * ARCMIN * scale
        amp = pp[:, None] / 2.0 * np.asarray(TE_SHARES)[None, :]
        phase = rng.uniform(0.0, 2 * np.pi, (N_JOINTS, len(TE_SHARES)))
        orders = np.array([1.0, 2.0, 2.0 * gear_ratio])
        return TransmissionError(orders, amp, phase, enabled)

    def offset(self, q: np.ndarray) -> np.ndarray:
        """Angle error (..., 6) at joint angles q (..., 6)."""
        if not self.enabled:
            return np.zeros_like(q)
        arg = q[..., :, None] * self.orders + self.phase
        return np.sum(self.amplitude * np.sin(arg), axis=-1)


@dataclass
class HardeningStiffness:
    """Three-segment torsional stiffness K1 < K2 < K3 with limit torques T1 < T2 (reducer
    catalogues), in place of one constant k: the robot file's k_j is K3, the catalogue ratios
    give K1, K2 and the limit torsion angles give T1, T2. scale blends linear (0) to catalogue
    shape (1)."""

    k: np.ndarray  # (6, 3) Nm/rad: K1, K2, K3
    t: np.ndarray  # (6, 2) Nm: T1, T2

    @staticmethod
    def of(stiffness: np.ndarray, scale: float, enabled: bool = True) -> HardeningStiffness:
        k3 = np.asarray(stiffness, float)
        s = scale if enabled else 0.0
        k1 = k3 * (1.0 - s * (1.0 - K1_OVER_K3))
        k2 = k3 * (1.0 - s * (1.0 - K2_OVER_K3))
        t1 = k1 * PHI1_RAD
        t2 = t1 + k2 * PHI12_RAD
        return HardeningStiffness(np.stack([k1, k2, k3], -1), np.stack([t1, t2], -1))

    def deflection(self, torque: np.ndarray) -> np.ndarray:
        """-phi(tau): piecewise-linear torsion angle (catalogue equations), sign of tau."""
        k1, k2, k3 = self.k[:, 0], self.k[:, 1], self.k[:, 2]
        t1, t2 = self.t[:, 0], self.t[:, 1]
        a = np.abs(torque)
        phi = np.where(
            a <= t1,
            a / k1,
            np.where(a <= t2, t1 / k1 + (a - t1) / k2, t1 / k1 + (t2 - t1) / k2 + (a - t2) / k3),
        )
        return -np.sign(torque) * phi


@dataclass
class LinkBending:
    """Cantilever deflection of the long links under gravity and payload.

    Each link longer than MIN_LENGTH_M is a hollow aluminium tube (outer radius = the link
    capsule's, wall `wall_m`, Young's modulus E): the distal weight F at the tip, its moment M
    and the link's own weight w deflect the tip by F L^3/3EI + M L^2/2EI + w L^4/8EI and turn it
    by F L^2/2EI + M L/EI + w L^3/6EI (Euler-Bernoulli, static)."""

    ei: np.ndarray  # (6,) N m^2, inf where the link does not bend
    scale: float = 1.0
    enabled: bool = True

    MIN_LENGTH_M = 0.15

    @staticmethod
    def of(
        lengths: np.ndarray,
        radii: np.ndarray,
        youngs_GPa: float,
        wall_mm: float,
        scale: float,
        enabled: bool = True,
    ) -> LinkBending:
        ro = np.asarray(radii, float)
        ri = np.maximum(ro - wall_mm * 1e-3, 0.0)
        inertia = np.pi / 4.0 * (ro**4 - ri**4)
        ei = np.where(
            np.asarray(lengths) >= LinkBending.MIN_LENGTH_M, youngs_GPa * 1e9 * inertia, np.inf
        )
        return LinkBending(ei, scale, enabled)


@dataclass
class TrackerRegistration:
    """The tracker's frame against the robot bases: a slow rigid drift plus reflector seating.

    Drift: translation and rotation random walks (sigma per sqrt(hour)) about the tracker head,
    plus the stand's thermal growth alpha_stand * height * ambient dT along z. Seating: each
    reading's reflector centre is off by N(0, seating^2) per axis. translation_m and
    rotation_rad are live state (a cell's front pass advances them in place): copy them to
    keep a value."""

    translation_sigma_m: float
    rotation_sigma_rad: float
    stand_alpha_per_K: float
    seating_sigma_m: float
    enabled: bool = True
    translation_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def step(self, dt_s: float, steps: np.ndarray) -> None:
        """Advance by dt with the 6 standard normals `steps` (always drawn: aligned streams)."""
        if not self.enabled:
            return
        root = math.sqrt(dt_s / 3600.0)
        self.translation_m = self.translation_m + steps[:3] * self.translation_sigma_m * root
        self.rotation_rad = self.rotation_rad + steps[3:] * self.rotation_sigma_rad * root

    def apply(
        self, points: np.ndarray, origin: np.ndarray, ambient_K: float, seat: np.ndarray
    ) -> np.ndarray:
        """Points (..., 3) as the drifted tracker sees them; seat (..., 3) standard normals."""
        if not self.enabled:
            return points
        skew, shift = self.rotation_and_shift(origin, ambient_K)
        rel = points - origin
        return points + rel @ skew.T + shift + seat * self.seating_sigma_m

    def rotation_and_shift(
        self, origin: np.ndarray, ambient_K: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The drift's small rotation as a skew matrix (3, 3) and its translation (3,), the
        stand's growth included: apply adds rel @ skew.T + shift to each point."""
        rx, ry, rz = self.rotation_rad.tolist()  # floats build the array faster than scalars
        skew = np.array([[0.0, -rz, ry], [rz, 0.0, -rx], [-ry, rx, 0.0]])
        shift = self.translation_m + np.array(
            [0.0, 0.0, self.stand_alpha_per_K * origin[2] * ambient_K]
        )
        return skew, shift


@dataclass
class TemperatureGradient:
    """Links at different temperatures: link j (and the tool) heats towards w_j x the motor
    rise with its own time constant; w_j ~ U(1 - spread, 1 + spread), tau_j ~ U(tau range).
    The one visible sensor sits at the motor (ThermalExpansion.motor); the rest is truth only."""

    links: list[FirstOrderTemperature]  # 6 links + tool
    enabled: bool = True

    @staticmethod
    def draw(
        motor_rise_K: float,
        spread: float,
        tau_min_s: float,
        tau_max_s: float,
        rng: np.random.Generator,
        enabled: bool = True,
    ) -> TemperatureGradient:
        w = rng.uniform(1.0 - spread, 1.0 + spread, N_JOINTS + 1)
        tau = rng.uniform(tau_min_s, tau_max_s, N_JOINTS + 1)
        links = [
            FirstOrderTemperature(float(t), 0.0, motor_rise_K * float(f))
            for t, f in zip(tau, w, strict=True)
        ]
        return TemperatureGradient(links, enabled)

    def step(self, dt_s: float) -> None:
        for t in self.links:
            t.step(dt_s)

    def excess(self, motor_K: float) -> np.ndarray:
        """Each link's (and the tool's) temperature minus the sensor location's, (7,)."""
        if not self.enabled:
            return np.zeros(N_JOINTS + 1)
        return np.array([t.value_K for t in self.links]) - motor_K
