"""Tool-point shift from the bending of the long links, read off the twin's MuJoCo state.

After the twin has placed the links (compliance, backlash), each bending link is a cantilever
from its joint to the next joint: the weight of everything distal to it (links, payload with
its true mass and centre of mass) and its own weight bend it (unmodelled.LinkBending). The tip
displacement and rotation of every bending link carry the tool point with them (first order:
the deflections are microns, their products negligible).
"""

from __future__ import annotations

import mujoco
import numpy as np

from fleetcal.cells.robot import N_JOINTS


def _perp(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    return v - np.sum(v * u, axis=-1, keepdims=True) * u


def bending_shift(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    body_ids: np.ndarray,
    payload_ids: np.ndarray,
    site_ids: np.ndarray,
    ei: np.ndarray,
    scale: np.ndarray,
) -> np.ndarray:
    """Tool displacement (A, S, 3) for bending stiffness ei (A, 6) (inf: rigid) times scale (A,).

    body_ids (A, S, 8): base, link1..6, flange; payload_ids, site_ids (A, S)."""
    ids = np.concatenate([body_ids[:, :, 1:8], payload_ids[:, :, None]], axis=2)  # (A, S, 8)
    mass = model.body_mass[ids]
    com = data.xipos[ids]
    origin = data.xpos[body_ids[:, :, 1:8]]  # link1..6 and flange origins
    tool = data.site_xpos[site_ids]
    g = np.asarray(model.opt.gravity, float)
    shift = np.zeros(tool.shape)
    for j in range(N_JOINTS):
        flex = np.isfinite(ei[:, j]) & (scale > 0)
        if not flex.any():
            continue
        inv_ei = np.where(flex, scale / np.where(flex, ei[:, j], 1.0), 0.0)[:, None, None]
        p0, p1 = origin[:, :, j], origin[:, :, j + 1]
        span = p1 - p0
        length = np.linalg.norm(span, axis=-1, keepdims=True)
        u = span / np.maximum(length, 1e-9)
        m_d = mass[:, :, j + 1 :].sum(axis=-1)[..., None]
        c_d = np.sum(mass[:, :, j + 1 :, None] * com[:, :, j + 1 :], axis=2) / np.maximum(
            m_d, 1e-12
        )
        force = m_d * g
        moment = _perp(np.cross(c_d - p1, force), u)
        f_p = _perp(force, u)
        w_p = _perp(mass[:, :, j, None] * g / np.maximum(length, 1e-9), u)
        turn = (
            np.cross(u, f_p) * length**2 / 2 + moment * length + np.cross(u, w_p) * length**3 / 6
        ) * inv_ei
        move = (
            f_p * length**3 / 3 + np.cross(moment, u) * length**2 / 2 + w_p * length**4 / 8
        ) * inv_ei
        shift += move + np.cross(turn, tool - p1)
    return shift
