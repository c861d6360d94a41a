"""The hidden truth of one arm: geometric errors plus its non-geometric processes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.effects import (
    ARCMIN,
    Backlash,
    JointCompliance,
    RepeatabilityNoise,
    ThermalExpansion,
    Wear,
)
from fleetcal.cells.params import N_PARAMS, candidate_mask, index
from fleetcal.cells.robot import N_JOINTS, Robot
from fleetcal.cells.scenario_schema import EffectsSection, ErrorsSection


def draw_geometric_errors(
    robot: Robot, errors: ErrorsSection, rng: np.random.Generator
) -> np.ndarray:
    """x_true ~ N(0, diag(sigma^2)) with the scenario's 1-sigma magnitudes (39 normals drawn)."""
    z = rng.standard_normal(N_PARAMS)
    sigma = np.zeros(N_PARAMS)
    deg, mm = np.deg2rad(1.0), 1e-3
    for j in range(N_JOINTS):
        sigma[index(j, "dtheta")] = errors.joint_offset_deg * deg
        sigma[index(j, "dd")] = errors.length_mm * mm
        sigma[index(j, "da")] = errors.length_mm * mm
        sigma[index(j, "dalpha")] = errors.twist_deg * deg
        sigma[index(j, "dbeta")] = errors.beta_deg * deg
    sigma[30:33] = errors.base_position_mm * mm
    sigma[33:36] = errors.base_rotation_deg * deg
    sigma[36:39] = errors.tool_mm * mm
    # Beta only exists where the axes are parallel; elsewhere dalpha already tilts the axis.
    return z * sigma * candidate_mask(robot, hayati=True)


@dataclass
class ArmTruth:
    x_geometric: np.ndarray
    compliance: JointCompliance
    backlash: Backlash
    thermal: ThermalExpansion
    wear: Wear
    repeatability: RepeatabilityNoise

    @staticmethod
    def draw(
        robot: Robot, errors: ErrorsSection, effects: EffectsSection, rng: np.random.Generator
    ) -> ArmTruth:
        x = draw_geometric_errors(robot, errors, rng)
        c, b, t, w, r = (
            effects.compliance,
            effects.backlash,
            effects.thermal,
            effects.wear,
            effects.repeatability,
        )
        return ArmTruth(
            x_geometric=x,
            compliance=JointCompliance.draw(
                robot.stiffness, c.stiffness_scale, c.spread, rng, c.enabled
            ),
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
        )

    def effective_parameters(self) -> np.ndarray:
        """Geometric truth right now: initial errors plus the wear drift of the joint offsets."""
        x = self.x_geometric.copy()
        x[0:30:5] += self.wear.offset_drift
        return x

    def link_angles(self, q_encoder: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """Where the links really are, given what the encoders say and the joint torques."""
        return q_encoder + self.compliance.deflection(torque) + self.backlash.offset(torque)
