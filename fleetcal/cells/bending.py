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

from fleetcal.cells import unmodelled_kernels


def bending_ids(body_ids: np.ndarray, payload_ids: np.ndarray) -> np.ndarray:
    """The bodies bending_shift reads (A, S, 8): link1..6, flange, payload, from the twin's
    body_ids (A, S, 8: base, link1..6, flange) and payload_ids (A, S). Fixed per twin."""
    return np.ascontiguousarray(np.concatenate([body_ids[:, :, 1:8], payload_ids[:, :, None]], 2))


def bending_shift(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    ids: np.ndarray,
    site_ids: np.ndarray,
    ei: np.ndarray,
    scale: np.ndarray,
) -> np.ndarray:
    """Tool displacement (A, S, 3) for bending stiffness ei (A, 6) (inf: rigid) times scale (A,).

    ids: bending_ids(...); site_ids (A, S)."""
    return unmodelled_kernels.bending_shift(
        model.body_mass,
        data.xipos,
        data.xpos,
        data.site_xpos,
        ids,
        np.ascontiguousarray(site_ids),
        np.ascontiguousarray(ei, dtype=float),
        np.ascontiguousarray(scale, dtype=float),
        np.asarray(model.opt.gravity, float),
    )
