"""Joint compliance and backlash as filter states: the elasto-geometric half of the steered EKF.

The strongest default classic on the regime suite is lm_elastic, whose model adds to the
geometry a link-angle deflection q - c * tau - b * sign(tau) per joint (c compliance in rad/Nm,
b half the backlash band in rad, tau the NOMINAL arm's holding torque at the declared payload,
cells/nominal_torques.py). A filter that carries c and b as 12 extra states per arm has the
same model and keeps a history-aware, steerable memory of it.

State layout of an elastic filter: the 39 geometric slots (params.py), then c_1..c_6, then
b_1..b_6. With the link angle theta = sign * q + offset + dtheta, dp/dq_j = sign_j * dp/ddtheta_j,
so the elastic Jacobian columns come from the geometric ones at the deflected angles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fleetcal.cells.elastic_kernels import with_elastic_columns
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.nominal_torques import NominalTorques, batch_torques
from fleetcal.cells.params import N_PARAMS, index
from fleetcal.cells.robot import N_JOINTS

N_ELASTIC = 2 * N_JOINTS
ARCMIN = np.deg2rad(1.0 / 60.0)
THETA_SLOTS = np.array([index(j, "dtheta") for j in range(N_JOINTS)])


@dataclass(frozen=True)
class ElasticPrior:
    """Prior and random-walk rates of the elastic states (lm_elastic's priors; the backlash
    walk lets the filter follow reducer wear)."""

    compliance_sigma: float = 1e-4  # rad/Nm, weak: rigid within a few times the real value
    backlash_sigma_arcmin: float = 2.0
    compliance_drift_per_sqrt_h: float = 1e-6
    backlash_drift_arcmin_per_sqrt_h: float = 0.3

    def sigma(self) -> np.ndarray:
        return np.concatenate(
            [
                np.full(N_JOINTS, self.compliance_sigma),
                np.full(N_JOINTS, self.backlash_sigma_arcmin * ARCMIN),
            ]
        )

    def drift_per_sqrt_h(self) -> np.ndarray:
        return np.concatenate(
            [
                np.full(N_JOINTS, self.compliance_drift_per_sqrt_h),
                np.full(N_JOINTS, self.backlash_drift_arcmin_per_sqrt_h * ARCMIN),
            ]
        )


class ElasticModel:
    """Nominal torques and the deflection of B arms (one row per arm)."""

    def __init__(self, arms: Sequence[ArmGeometry], prior: ElasticPrior = ElasticPrior()) -> None:
        self.prior = prior
        self.torque_models = [NominalTorques(g) for g in arms]
        self.sign = np.stack([np.asarray(g.robot.sign, float) for g in arms])  # (B, 6)
        self.rated = np.array([max(float(g.robot.rated_payload), 1e-6) for g in arms])

    def torques(self, q: np.ndarray, payload_kg: np.ndarray) -> np.ndarray:
        """Holding torques (B, M, 6) at joints q (B, M, 6) and payloads (B,) kg."""
        return batch_torques(self.torque_models, q, payload_kg)

    @staticmethod
    def link_angles(q: np.ndarray, tau: np.ndarray, z: np.ndarray) -> np.ndarray:
        """q - c tau - b sign(tau) for states z (B, 51): c = z[:, 39:45], b = z[:, 45:51]."""
        c = z[:, None, N_PARAMS : N_PARAMS + N_JOINTS]
        b = z[:, None, N_PARAMS + N_JOINTS :]
        return q - c * tau - b * np.sign(tau)

    def with_columns(
        self, J: np.ndarray, tau: np.ndarray, live: np.ndarray | None = None
    ) -> np.ndarray:
        """[J, d point / d (c, b)] (B, M, 3, 51) from the geometric Jacobian J (B, M, 3, 39) at
        the deflected angles: d/dc_j = -sign_j dp/dtheta_j tau_j, d/db_j = -sign_j dp/dtheta_j
        sign(tau_j) (elastic_kernels.with_elastic_columns); zero where live (B, M) is unset."""
        if live is None:
            live = np.ones(J.shape[:2], dtype=np.bool_)
        return with_elastic_columns(
            np.ascontiguousarray(J, float),
            np.ascontiguousarray(tau, float),
            self.sign,
            THETA_SLOTS,
            np.ascontiguousarray(live, dtype=np.bool_),
        )
