"""Held-out extrapolation poses: in the region x extrapolation_scale box, outside the region.

Each episode samples candidates from the arm type's library (poses.sample_in_region) and
keeps those whose tool point lies outside the measured region. Which library entries lie
outside depends only on the mounted arm, the region and the scale, so from the second
episode of the same arm on it is computed once (numpy FK of the library entries) and looked
up by index: a 4-arm reset spent 1.7 ms on the candidates' FK. A world seen once (training
draws a new one per reset) keeps the candidates' own FK, which is cheaper than the library's.
Per pose the FK and the frame change give bitwise the same numbers in any batch
(tests/cells/test_extrapolation_poses.py checks it), so the kept poses are unchanged.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from fleetcal.cells import pose_library
from fleetcal.cells.kinematics import ArmGeometry, tool_positions
from fleetcal.cells.params import N_PARAMS
from fleetcal.cells.poses import UnreachableRegionError, sample_indices_in_region
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.scenario_schema import Region, ValidationSection

MASKS = 256  # (arm, region, scale) masks kept, and as many keys seen once
_masks: OrderedDict[bytes, np.ndarray] = OrderedDict()
_seen: OrderedDict[bytes, None] = OrderedDict()


def clear() -> None:
    """Forget every mask (tests compare a cached and a fresh build)."""
    _masks.clear()
    _seen.clear()


def outside_region(geom: ArmGeometry, region: Region, q: np.ndarray) -> np.ndarray:
    """(len(q),) True where the tool point at q lies outside the region (base-frame box)."""
    inner = np.asarray(region.size_m) / 2
    center = geom.base_position + geom.base_rotation @ np.asarray(region.center_m)
    local = (tool_positions(geom, np.zeros(N_PARAMS), q)[0] - center) @ geom.base_rotation
    return ~np.all(np.abs(local) <= inner, axis=1)


def _remember(cache: OrderedDict, key: bytes, value) -> None:
    cache[key] = value
    cache.move_to_end(key)
    if len(cache) > MASKS:
        cache.popitem(last=False)


def _library_mask(
    geom: ArmGeometry, region: Region, scale: float, library: np.ndarray
) -> np.ndarray | None:
    """outside_region of the library entries, once this (arm, region, scale) has been seen
    before; None the first time."""
    key = pose_library.digest(geom.robot, region, scale, geom.base_position, geom.base_rotation)
    hit = _masks.get(key)
    if hit is not None and len(hit) >= len(library):
        _masks.move_to_end(key)
        return hit[: len(library)]  # the library only grows: a prefix is the same entries
    if key not in _seen:
        _remember(_seen, key, None)
        return None
    mask = outside_region(geom, region, library)
    _remember(_masks, key, mask)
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
        mask = _library_mask(geom, region, scale, library)
        outside = q[mask[idx] if mask is not None else outside_region(geom, region, q)]
        if len(outside) >= n:
            return outside[:n]
    return np.zeros((0, N_JOINTS))
