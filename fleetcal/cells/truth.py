"""The hidden truth of one arm: geometric errors plus its non-geometric processes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from fleetcal.cells.effects import (
    ARCMIN,
    Backlash,
    JointCompliance,
    RepeatabilityNoise,
    ThermalExpansion,
    Wear,
)
from fleetcal.cells.params import N_PARAMS, PER_JOINT, candidate_mask
from fleetcal.cells.readings import PayloadTruth
from fleetcal.cells.robot import N_JOINTS, Robot
from fleetcal.cells.scenario_schema import (
    BendingSection,
    EffectsSection,
    ErrorsSection,
    ReadingsSection,
)
from fleetcal.cells.unmodelled import (
    HardeningStiffness,
    LinkBending,
    TemperatureGradient,
    TransmissionError,
)


def draw_geometric_errors(
    robot: Robot, errors: ErrorsSection, rng: np.random.Generator
) -> np.ndarray:
    """x_true ~ N(0, diag(sigma^2)) with the scenario's 1-sigma magnitudes (39 normals drawn)."""
    z = rng.standard_normal(N_PARAMS)
    sigma, mask = _fixed(robot, errors)
    return z * sigma * mask


def geometric_sigma(errors: ErrorsSection) -> np.ndarray:
    """(39,) the scenario's 1-sigma magnitude of each geometric error parameter."""
    sigma = np.zeros(N_PARAMS)
    deg, mm = np.deg2rad(1.0), 1e-3
    per_joint = sigma[: N_JOINTS * len(PER_JOINT)].reshape(N_JOINTS, len(PER_JOINT))  # a view
    per_joint[:, PER_JOINT.index("dtheta")] = errors.joint_offset_deg * deg
    per_joint[:, PER_JOINT.index("dd")] = errors.length_mm * mm
    per_joint[:, PER_JOINT.index("da")] = errors.length_mm * mm
    per_joint[:, PER_JOINT.index("dalpha")] = errors.twist_deg * deg
    per_joint[:, PER_JOINT.index("dbeta")] = errors.beta_deg * deg
    sigma[30:33] = errors.base_position_mm * mm
    sigma[33:36] = errors.base_rotation_deg * deg
    sigma[36:39] = errors.tool_mm * mm
    return sigma


T = TypeVar("T")
FIXED_ENTRIES = 256
# What a draw computes from the robot and a scenario section alone (no random number), kept
# per pair of objects: a 64-arm reset asked for each 64 times. The objects are held here, so
# their ids cannot be reused, and both are immutable.
_fixed_parts: dict[tuple[int, int], tuple[object, object, object]] = {}
_bendings: dict[tuple[int, int], tuple[object, object, object]] = {}


def clear() -> None:
    """Forget what draws keep per robot and section (tests compare a cached and a fresh
    build)."""
    _fixed_parts.clear()
    _bendings.clear()


def _kept(store: dict, robot: Robot, section: object, make: Callable[[], T]) -> T:
    """make(), computed once per (robot, section) pair of objects in store."""
    hit = store.get((id(robot), id(section)))
    if hit is not None and hit[0] is robot and hit[1] is section:
        return hit[2]
    value = make()
    if len(store) >= FIXED_ENTRIES:
        store.clear()
    store[(id(robot), id(section))] = (robot, section, value)
    return value


def _fixed(robot: Robot, errors: ErrorsSection) -> tuple[np.ndarray, np.ndarray]:
    """The draw's sigma (39,) and candidate mask (39,), read-only."""

    def make() -> tuple[np.ndarray, np.ndarray]:
        # Beta only exists where the axes are parallel; elsewhere dalpha already tilts it.
        parts = (geometric_sigma(errors), candidate_mask(robot, hayati=True))
        for v in parts:
            v.flags.writeable = False
        return parts

    return _kept(_fixed_parts, robot, errors, make)


def _bending(robot: Robot, section: BendingSection) -> LinkBending:
    """LinkBending.of the robot's links; each truth gets its own copy."""

    def make() -> LinkBending:
        b, lengths = section, np.hypot(robot.a, robot.d)
        return LinkBending.of(
            lengths, robot.link_radii, b.youngs_modulus_GPa, b.wall_mm, b.scale, b.enabled
        )

    made = _kept(_bendings, robot, section, make)
    return LinkBending(made.ei.copy(), made.scale, made.enabled)


@dataclass
class ArmTruth:
    x_geometric: np.ndarray
    compliance: JointCompliance
    backlash: Backlash
    thermal: ThermalExpansion
    wear: Wear
    repeatability: RepeatabilityNoise
    transmission: TransmissionError
    hardening: HardeningStiffness
    bending: LinkBending
    gradient: TemperatureGradient
    payload: PayloadTruth

    @staticmethod
    def draw(
        robot: Robot,
        errors: ErrorsSection,
        effects: EffectsSection,
        rng: np.random.Generator,
        unmodelled_rng: np.random.Generator,
        readings: ReadingsSection,
    ) -> ArmTruth:
        """Geometric and classic effects from rng (the truth stream); the unmodelled effects
        and the payload's truth from unmodelled_rng, so their switches move no other draw."""
        x = draw_geometric_errors(robot, errors, rng)
        c, b, t, w, r = (
            effects.compliance,
            effects.backlash,
            effects.thermal,
            effects.wear,
            effects.repeatability,
        )
        compliance = JointCompliance.draw(
            robot.stiffness, c.stiffness_scale, c.spread, rng, c.enabled
        )
        tr, hd, bd, gr = effects.transmission, effects.hardening, effects.bending, effects.gradient
        u = unmodelled_rng
        return ArmTruth(
            x_geometric=x,
            compliance=compliance,
            backlash=Backlash.draw(b.min_arcmin, b.max_arcmin, rng, b.enabled),
            thermal=ThermalExpansion.draw(
                t.alpha_per_K, t.motor_rise_K, t.tau_min_s, t.tau_max_s, rng, t.enabled
            ),
            wear=Wear(
                np.deg2rad(w.offset_deg_per_sqrt_h), w.backlash_arcmin_per_h * ARCMIN, w.enabled
            ),
            repeatability=RepeatabilityNoise(
                robot.repeatability / 3.6 * r.scale if r.enabled else 0.0
            ),
            transmission=TransmissionError.draw(
                tr.accuracy_arcmin, tr.gear_ratio, tr.scale, u, tr.enabled
            ),
            hardening=HardeningStiffness.of(compliance.stiffness, hd.scale, hd.enabled),
            bending=_bending(robot, bd),
            gradient=TemperatureGradient.draw(
                t.motor_rise_K, gr.spread, t.tau_min_s, t.tau_max_s, u, gr.enabled and t.enabled
            ),
            payload=PayloadTruth(
                float(u.standard_normal() * readings.payload_mass_error),
                u.standard_normal(3) * readings.payload_com_offset_mm * 1e-3,
            ),
        )

    def effective_parameters(self) -> np.ndarray:
        """Geometric truth right now: initial errors plus the wear drift of the joint offsets."""
        x = self.x_geometric.copy()
        x[0:30:5] += self.wear.offset_drift
        return x

    def link_angles(self, q_encoder: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """Where the links really are, given what the encoders say and the joint torques."""
        q = q_encoder + self.transmission.offset(q_encoder)
        twist = self.hardening.deflection(torque) if self.compliance.enabled else 0.0
        return q + twist + self.backlash.offset(torque)

    def gradient_offsets(self, robot: Robot) -> np.ndarray:
        """Parameter offsets (39,) of the links' (and tool's) temperatures above the sensor's:
        alpha * L * (T_link - T_sensor) on the nominal a, d and tool point."""
        dx = np.zeros(N_PARAMS)
        if not (self.thermal.enabled and self.gradient.enabled):
            return dx
        ex = self.gradient.excess(self.thermal.motor.value_K) * self.thermal.alpha_per_K
        dx[2:30:5] = robot.a * ex[:N_JOINTS]
        dx[1:30:5] = robot.d * ex[:N_JOINTS]
        dx[36:39] = robot.tool_point * ex[N_JOINTS]
        return dx
