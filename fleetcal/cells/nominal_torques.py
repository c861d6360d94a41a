"""Holding torques of the NOMINAL arm: the dynamics model an elasto-geometric estimator uses.

An estimator that models joint deflection q - c * tau - b * sign(tau) needs tau from what it
knows: the datasheet link masses and the declared payload, never the truth's masses or the
true payload. MuJoCo computes them (mj_rne on a compiled copy of the arm).

Gravity torques depend on the base orientation but not on where the base stands, so one
compiled model serves every arm of a type and mounting attitude (the base is moved to the
origin; `at_origin=False` keeps it where it stands, for lm_elastic's records); the models
are kept per process, since compiling costs tens of ms.

A bank of filters asks for the same torques many times an update (every member's batch,
every member's validation poses): the last TORQUE_MEMO answers are kept, keyed by the arm's
model, the payload and the poses, so a repeated question is a lookup instead of a MuJoCo
pass. A new question runs on the smallest compiled replica count that holds its poses
(SLOT_SIZES). The caches and the models' MjData are per process and unlocked: calibrators
run in worker processes, never in threads that share one.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.twin_model import TwinModel

TORQUE_SLOTS = 64
# Compiled replica counts: a batch of 8 poses runs on 8 replicas, not 64 (4-5x less MuJoCo
# time). Each replica is an independent subtree, so the count changes no torque (bitwise,
# tests/cells/test_nominal_torques.py).
SLOT_SIZES = (8, 16, 32, TORQUE_SLOTS)
TORQUE_MEMO = 256  # answers kept per process (a 40-pose answer is 2 kB)
COMPILED_MODELS = 64  # (arm, attitude, placement, replicas) models kept per process
_MODELS: OrderedDict[bytes, TwinModel] = OrderedDict()
_ANSWERS: OrderedDict[bytes, np.ndarray] = OrderedDict()


def _attitude_key(geom: ArmGeometry) -> bytes:
    rb = geom.robot
    h = hashlib.blake2b(digest_size=16)
    for v in (rb.a, rb.d, rb.alpha, rb.offset, rb.sign, rb.link_radii, rb.link_masses,
              rb.tool_point, geom.base_rotation):  # fmt: skip
        h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


def _slots_for(n: int) -> int:
    """The smallest compiled replica count that holds n poses (at most TORQUE_SLOTS)."""
    return next(s for s in SLOT_SIZES if s >= min(n, TORQUE_SLOTS))


def _model_key(geom: ArmGeometry, at_origin: bool) -> bytes:
    key = _attitude_key(geom)
    if at_origin:
        return key + b"origin"
    return key + np.ascontiguousarray(geom.base_position, dtype=float).tobytes()


def _model_for(geom: ArmGeometry, at_origin: bool, slots: int) -> TwinModel:
    key = _model_key(geom, at_origin) + slots.to_bytes(2, "little")
    twin = _MODELS.get(key)
    if twin is None:
        base = np.zeros(3) if at_origin else np.asarray(geom.base_position, float)
        placed = ArmGeometry(geom.robot, base, np.asarray(geom.base_rotation, float))
        twin = _MODELS[key] = TwinModel([placed], slots)
        if len(_MODELS) > COMPILED_MODELS:
            _MODELS.popitem(last=False)
    _MODELS.move_to_end(key)
    return twin


class NominalTorques:
    """Holding torques (N, 6) of one nominal arm at joints q (N, 6) and a payload in kg.

    at_origin=False computes them on the arm where it stands instead: lm_elastic's model
    since it was written. The base's position moves the torques in their last bits only, but
    a robust LM solve carries that far (0.02 mm on a trace), so its records keep it."""

    def __init__(self, geom: ArmGeometry, at_origin: bool = True) -> None:
        self._geom, self._at_origin = geom, at_origin
        self._key = _model_key(geom, at_origin)
        # replicas -> model; the 8-replica one (a batch, the validation poses) compiles now, at
        # the calibrator's reset, so no update's time includes a compile of it
        small = SLOT_SIZES[0]
        self._twins: dict[int, TwinModel] = {small: _model_for(geom, at_origin, small)}

    def _twin(self, slots: int) -> TwinModel:
        twin = self._twins.get(slots)
        if twin is None:
            twin = self._twins[slots] = _model_for(self._geom, self._at_origin, slots)
        return twin

    def __call__(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        q = np.ascontiguousarray(q, dtype=float).reshape(-1, N_JOINTS)
        key = self._key + np.float64(payload_kg).tobytes() + q.tobytes()
        hit = _ANSWERS.get(key)
        if hit is not None:
            _ANSWERS.move_to_end(key)
            return hit.copy()
        out = self._solve(q, payload_kg)
        _ANSWERS[key] = out.copy()
        if len(_ANSWERS) > TORQUE_MEMO:
            _ANSWERS.popitem(last=False)
        return out

    def _solve(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        out = np.empty((len(q), N_JOINTS))
        for s in range(0, len(q), TORQUE_SLOTS):
            chunk = q[s : s + TORQUE_SLOTS]
            slots = _slots_for(len(chunk))
            twin = self._twin(slots)
            twin.set_payloads(np.array([float(payload_kg)]))
            padded = np.zeros((1, slots, N_JOINTS))
            padded[0, : len(chunk)] = chunk
            out[s : s + len(chunk)] = twin.joint_torques(padded)[0, : len(chunk)]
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
