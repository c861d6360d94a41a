"""Elasto-geometric least squares: LM that also identifies joint compliance and backlash.

The geometric-only calibrators cannot absorb deflection that changes with pose and payload.
This one models what the twin's truth does, from datasheet facts only: the link angle is
q - c * tau(q, payload) - b * sign(tau), with tau the holding torque of the NOMINAL arm
(datasheet link masses, declared payload; computed by MuJoCo), c_j the joint compliance
(rad/Nm) and b_j half the backlash band (rad). c and b join the identifiable geometric
parameters in one Levenberg-Marquardt/TRF solve with a weak prior (rigid, no backlash).
"""

from __future__ import annotations

import importlib
from collections import deque

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.kinematics import ChainState, chain, chain_jacobian, cross3
from fleetcal.cells.nominal_torques import NominalTorques
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.robot import N_JOINTS
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.last_point import LastPoint
from fleetcal.policies.options import check_options

ARCMIN = np.deg2rad(1.0 / 60.0)


class ElastoGeometricCalibrator(Calibrator):
    name = "lm_elastic"

    def __init__(
        self,
        window: int | None = None,
        robust: bool = True,
        robust_scale_um: float = 60.0,
        compliance_prior: float = 1e-4,
        backlash_prior_arcmin: float = 2.0,
        max_nfev: int = 30,
    ) -> None:
        check_options("lm_elastic", {k: v for k, v in locals().items() if k != "self"})
        self.window = window
        self.robust = robust
        self.robust_scale = robust_scale_um * 1e-6
        self.c_prior = compliance_prior
        self.b_prior = backlash_prior_arcmin * ARCMIN
        self.max_nfev = max_nfev

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        importlib.import_module("scipy.optimize")  # loaded here, outside every timed update
        self.torques = NominalTorques(problem.geom, at_origin=False)
        self.history: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=self.window)
        self.c = np.zeros(N_JOINTS)
        self.b = np.zeros(N_JOINTS)
        return super().reset(problem)

    def _link_angles(
        self, q: np.ndarray, tau: np.ndarray, c: np.ndarray, b: np.ndarray
    ) -> np.ndarray:
        return q - c * tau - b * np.sign(tau)

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        tau = self.torques(q, payload_kg)
        return self.problem.predict(self.x, self._link_angles(q, tau, self.c, self.b))

    def _walk(self, x, c, b, q, tau) -> tuple[np.ndarray, np.ndarray, ChainState]:
        """Link angles and the chain at (x, c, b): residual and Jacobian both start here."""
        ql = self._link_angles(q, tau, c, b)
        return x, ql, chain(self.problem.geom, x, ql)

    def _jacobian(self, x, ql, ch, tau) -> np.ndarray:
        pb = self.problem
        p = ch.point[0]
        Jg = chain_jacobian(pb.geom, x, ql, ch)[0].reshape(-1, N_PARAMS)[:, pb.identifiable]
        z = ch.rotations[0, :, :N_JOINTS, :, 2]
        o = ch.origins[0, :, :N_JOINTS]
        dpdq = cross3(z, p[:, None, :] - o) * pb.geom.robot.sign[None, :, None]  # (N, 6, 3)
        Jc = -(dpdq * tau[:, :, None]).transpose(0, 2, 1).reshape(-1, N_JOINTS)
        Jb = -(dpdq * np.sign(tau)[:, :, None]).transpose(0, 2, 1).reshape(-1, N_JOINTS)
        return np.hstack([Jg, Jc, Jb])

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        rated = self.problem.geom.robot.rated_payload
        payload = context.payload_fraction * rated if context is not None else 0.0
        for bt in batches:
            if len(bt):
                self.history.append((bt.q, bt.points, self.torques(bt.q, payload)))
        if not self.history:
            return self.x.copy()
        q = np.concatenate([h[0] for h in self.history])
        pts = np.concatenate([h[1] for h in self.history])
        tau = np.concatenate([h[2] for h in self.history])
        pb = self.problem
        idx = pb.identifiable
        n = len(idx)
        sig = pb.meas_sigma_m
        w = np.concatenate(
            [
                sig / pb.prior_sigma[idx],
                np.full(N_JOINTS, sig / self.c_prior),
                np.full(N_JOINTS, sig / self.b_prior),
            ]
        )

        def split(zz):
            x = self.x.copy()
            x[idx] = zz[:n]
            return x, zz[n : n + N_JOINTS], zz[n + N_JOINTS :]

        at = LastPoint(lambda zz: self._walk(*split(zz), q, tau))  # one chain per point

        def fun(zz):
            r = (pts - at(zz)[2].point[0]).reshape(-1)
            return np.concatenate([-r, w * zz])

        def jac(zz):
            return np.vstack([self._jacobian(*at(zz), tau), np.diag(w)])

        from scipy.optimize import least_squares  # slow to import: reset() loads it

        z0 = np.concatenate([self.x[idx], self.c, self.b])
        scale = np.concatenate(
            [pb.prior_sigma[idx], np.full(N_JOINTS, self.c_prior), np.full(N_JOINTS, self.b_prior)]
        )
        res = least_squares(
            fun,
            z0,
            jac=jac,
            method="trf",
            loss="soft_l1" if self.robust else "linear",
            f_scale=self.robust_scale,
            x_scale=scale,
            max_nfev=self.max_nfev,
        )
        x_new, c_new, b_new = split(res.x)
        self.c = self.c + np.clip(c_new - self.c, -self.c_prior, self.c_prior)
        self.b = self.b + np.clip(b_new - self.b, -self.b_prior, self.b_prior)
        return self._bounded(x_new)
