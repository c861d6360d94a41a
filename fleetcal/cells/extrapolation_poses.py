"""Held-out extrapolation poses: in the region x extrapolation_scale box, outside the region.

Each episode samples candidates from the arm type's library (poses.sample_in_region) and
keeps those whose tool point lies outside the measured region. Which library entries lie
outside depends only on the mounted arm, the region and the scale, so it is computed once
per arm (numpy FK of the library entries) and looked up by index: a 4-arm reset spent 1.7 ms
on this FK. Per pose the FK and the frame change give bitwise the same numbers in any batch
(tests/cells/test_extrapolation_poses.py checks it), so the kept poses are unchanged.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry, tool_positions
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.poses import UnreachableRegionError, sample_indices_in_region
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.scenario_schema import Region, ValidationSection

MASKS = 256  # (arm, region, scale) masks kept
_masks: OrderedDict[tuple, tuple[ArmGeometry, np.ndarray]] = OrderedDict()


def clear() -> None:
    """Forget every mask (tests compare a cached and a fresh build)."""
    _masks.clear()


def outside_region(geom: ArmGeometry, region: Region, q: np.ndarray) -> np.ndarray:
    """(len(q),) True where the tool point at q lies outside the region (base-frame box)."""
    inner = np.asarray(region.size_m) / 2
    center = geom.base_position + geom.base_rotation @ np.asarray(region.center_m)
    local = (tool_positions(geom, np.zeros(N_PARAMS), q)[0] - center) @ geom.base_rotation
    return ~np.all(np.abs(local) <= inner, axis=1)


def _library_mask(geom: ArmGeometry, region: Region, scale: float, q: np.ndarray) -> np.ndarray:
    """outside_region of the library entries q, kept per (arm, region, scale); the geometry
    is held with it, so its id cannot be reused."""
    key = (id(geom), tuple(region.center_m), tuple(region.size_m), float(scale))
    hit = _masks.get(key)
    if hit is not None and hit[0] is geom and len(hit[1]) >= len(q):
        _masks.move_to_end(key)
        return hit[1][: len(q)]  # the library only grows: a prefix is the same entries
    mask = outside_region(geom, region, q)
    _masks[key] = (geom, mask)
    if len(_masks) > MASKS:
        _masks.popitem(last=False)
    return mask


def extrapolation_poses(
    geom: ArmGeometry, region: Region, spec: ValidationSection, rng: np.random.Generator
) -> np.ndarray:
    """spec.extrapolation_count held-out poses outside the region; none where the arm cannot
    reach that shell (its E_rms is then reported as missing)."""
    if spec.extrapolation_count == 0:
        return np.zeros((0, N_JOINTS))
    n = spec.extrapolation_count
    scale = spec.extrapolation_scale
    for factor in (4, 16):
        try:
            library, idx = sample_indices_in_region(geom, region, factor * n, rng, scale)
        except UnreachableRegionError:
            break
        q = library[idx]
        outside = q[_library_mask(geom, region, scale, library)[idx]]
        if len(outside) >= n:
            return outside[:n]
    return np.zeros((0, N_JOINTS))
