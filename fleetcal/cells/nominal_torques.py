"""Holding torques of the NOMINAL arm: the dynamics model an elasto-geometric estimator uses.

An estimator that models joint deflection q - c * tau - b * sign(tau) needs tau from what it
knows: the datasheet link masses and the declared payload, never the truth's masses or the
true payload. MuJoCo computes them (mj_rne on a compiled copy of the arm).

Gravity torques depend on the base orientation but not on where the base stands, so one
compiled model serves every arm of a type and mounting attitude (the base is moved to the
origin); the models are kept per process, since compiling costs tens of ms.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.twin_model import TwinModel

TORQUE_SLOTS = 64
_MODELS: dict[bytes, TwinModel] = {}


def _attitude_key(geom: ArmGeometry) -> bytes:
    rb = geom.robot
    h = hashlib.blake2b(digest_size=16)
    for v in (rb.a, rb.d, rb.alpha, rb.offset, rb.sign, rb.link_radii, rb.link_masses,
              rb.tool_point, geom.base_rotation):  # fmt: skip
        h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


def _model_for(geom: ArmGeometry) -> TwinModel:
    key = _attitude_key(geom)
    twin = _MODELS.get(key)
    if twin is None:
        at_origin = ArmGeometry(geom.robot, np.zeros(3), np.asarray(geom.base_rotation, float))
        twin = _MODELS[key] = TwinModel([at_origin], TORQUE_SLOTS)
    return twin


class NominalTorques:
    """Holding torques (N, 6) of one nominal arm at joints q (N, 6) and a payload in kg."""

    def __init__(self, geom: ArmGeometry) -> None:
        self.twin = _model_for(geom)

    def __call__(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        q = np.asarray(q, float).reshape(-1, N_JOINTS)
        self.twin.set_payloads(np.array([float(payload_kg)]))
        out = np.empty((len(q), N_JOINTS))
        for s in range(0, len(q), TORQUE_SLOTS):
            chunk = q[s : s + TORQUE_SLOTS]
            padded = np.zeros((1, TORQUE_SLOTS, N_JOINTS))
            padded[0, : len(chunk)] = chunk
            out[s : s + len(chunk)] = self.twin.joint_torques(padded)[0, : len(chunk)]
        return out


def batch_torques(
    models: Sequence[NominalTorques], q: np.ndarray, payload_kg: np.ndarray
) -> np.ndarray:
    """Torques (B, M, 6) of B arms at joints q (B, M, 6) with payloads (B,) kg."""
    q = np.asarray(q, float)
    out = np.empty(q.shape)
    for b, model in enumerate(models):
        out[b] = model(q[b], float(payload_kg[b]))
    return out
