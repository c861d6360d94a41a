"""The information limit of a pose program: the Cramér-Rao bound of the identifiable
parameters and the validation E_rms it predicts.

Fisher information F = sum_n J_n^T Sigma_n^-1 J_n over every planned measurement, with J_n the
identification Jacobian (3 x P) at the nominal model and Sigma_n the tracker's anisotropic,
distance-dependent covariance at that point (radial along the line of sight, transverse
across it, both growing with distance, as tracker_noise draws them) plus the arm's
repeatability scatter. No unbiased estimator beats C = F^-1; the validation error it implies is
sqrt(mean_i tr(J_i C J_i^T)) over the validation poses. A calibrator far above it is held up by
model error (or a poor estimator), not by the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry, chain, identification_jacobian
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.tracker import TrackerSpec


def point_covariances(points: np.ndarray, spec: TrackerSpec, scatter_sigma_m: float) -> np.ndarray:
    """Covariance (N, 3, 3) of a tracker reading of each point (N, 3), in metres squared."""
    rel = np.asarray(points, float) - np.asarray(spec.position, float)
    raw = np.linalg.norm(rel, axis=1)
    e = rel / np.maximum(raw, 1e-9)[:, None]
    extra = spec.growth_um_per_m * (raw - spec.reference_distance_m)
    sr = np.maximum(spec.radial_um + extra, 0.5 * spec.radial_um) * 1e-6
    st = np.maximum(spec.transverse_um + extra, 0.5 * spec.transverse_um) * 1e-6
    radial = e[:, :, None] * e[:, None, :]
    eye = np.eye(3)[None]
    return (
        sr[:, None, None] ** 2 * radial
        + st[:, None, None] ** 2 * (eye - radial)
        + scatter_sigma_m**2 * eye
    )


@dataclass(frozen=True)
class InformationLimit:
    covariance: np.ndarray  # (P, P) CRB of the identifiable parameters
    predicted_e_rms_m: float  # validation E_rms the bound predicts
    points: int  # measurements counted

    @property
    def predicted_e_rms_mm(self) -> float:
        return self.predicted_e_rms_m * 1e3


def information_limit(
    geom: ArmGeometry,
    identifiable: np.ndarray,
    q_measured: np.ndarray,
    q_validation: np.ndarray,
    spec: TrackerSpec,
    scatter_sigma_m: float = 0.0,
) -> InformationLimit:
    """CRB of the identifiable parameters from the measured joints (N, 6) and the E_rms it
    predicts on the validation joints (V, 6)."""
    x0 = np.zeros(N_PARAMS)
    idx = np.asarray(identifiable, int)
    J = identification_jacobian(geom, x0, q_measured)[0][:, :, idx]  # (N, 3, P)
    pts = chain(geom, x0, q_measured).point[0]
    info = np.linalg.inv(point_covariances(pts, spec, scatter_sigma_m))  # (N, 3, 3)
    fisher = np.einsum("nip,nij,njq->pq", J, info, J)
    cov = np.linalg.pinv(fisher, rcond=1e-12, hermitian=True)
    return InformationLimit(cov, predicted_e_rms_m(geom, idx, cov, q_validation), len(q_measured))


def predicted_e_rms_m(
    geom: ArmGeometry, identifiable: np.ndarray, covariance: np.ndarray, q: np.ndarray
) -> float:
    """sqrt(mean_i tr(J_i C J_i^T)) over joints q (V, 6): the E_rms a parameter error of
    covariance C leaves at those poses (NaN for no poses)."""
    if len(q) == 0:
        return float("nan")
    idx = np.asarray(identifiable, int)
    Jv = identification_jacobian(geom, np.zeros(N_PARAMS), q)[0][:, :, idx]  # (V, 3, P)
    per_pose = np.einsum("vip,pq,viq->v", Jv, covariance, Jv)
    return float(np.sqrt(per_pose.mean()))
