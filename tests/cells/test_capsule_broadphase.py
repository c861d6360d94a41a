"""The compiled arm-arm check prunes pairs and beams (nearest box first, boxes around each
beam); what it returns must be bitwise the all-pairs answer of the same distance formula."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import capsule_kernels as ck
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.collision_world import workspace_for


def _all_pairs(world, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every pair and every beam, no pruning: clearance (capped) and occlusion (A, N)."""
    f = world.stack.frames(np.zeros((q.shape[0], 39)), q)
    A, N = q.shape[:2]
    p0, p1 = f.origins[:, :, :6], f.origins[:, :, 1:]
    sphere = world._sphere[:, None, :, None]  # sphere links sit at their centre
    mid = 0.5 * (p0 + p1)
    p0, p1 = np.where(sphere, mid, p0), np.where(sphere, mid, p1)
    clear = np.full((A, N), world.cap)
    occluded = np.zeros((A, N), bool)
    for n in range(N):
        for a in range(A):
            for b in range(A):
                if a == b:
                    continue
                lo, hi = min(a, b), max(a, b)
                d = max(ck._arm_pair(p0, p1, world.radii, lo, hi, n), 0.0)
                clear[a, n] = min(clear[a, n], d)
                for j in range(6):
                    s = ck.segment_distance(world.tracker, f.point[a, n], p0[b, n, j], p1[b, n, j])
                    occluded[a, n] |= s - (world.beam_radius + world.radii[b, j]) < 0.0
    return clear, occluded


@pytest.mark.parametrize("arms", [9, 30])
def test_pruned_check_is_bitwise_the_all_pairs_answer(arms: int) -> None:
    for spacing in (0.7, 1.3):
        loaded = grid_cell(arms, spacing_m=spacing, iterations=2, tracker_m=(1.3, 1.3, 1.0))
        world = workspace_for(loaded)
        q = np.random.default_rng(3).uniform(-np.pi, np.pi, (arms, 6, 6))
        _, clearance, occluded = world.check(q)
        want_clear, want_occ = _all_pairs(world, q)
        assert clearance.tobytes() == want_clear.tobytes()
        assert np.array_equal(occluded, want_occ)
    assert occluded.any() and (clearance < world.cap).all()


def test_link_pair_pruning_is_bitwise_every_pair_distance() -> None:
    """Arms from overlapping to far apart, sphere links included: the pruned pair distance is
    the all-link-pairs one, bit for bit, for every pair and slot."""
    rng = np.random.default_rng(11)
    loaded = grid_cell(6, spacing_m=0.5, iterations=2)
    world = workspace_for(loaded)
    q = rng.uniform(-np.pi, np.pi, (6, 40, 6))
    f = world.stack.frames(np.zeros((6, 39)), q)
    p0, p1 = f.origins[:, :, :6].copy(), f.origins[:, :, 1:].copy()
    p1[:, :, 5] = p0[:, :, 5]  # a point link: a zero-length segment
    seg_lo, seg_hi = np.minimum(p0, p1), np.maximum(p0, p1)
    scratch = np.empty(36)
    signs = set()
    for n in range(q.shape[1]):
        for a in range(6):
            for b in range(a + 1, 6):
                want = ck._arm_pair(p0, p1, world.radii, a, b, n)
                got = ck._arm_pair_pruned(p0, p1, seg_lo, seg_hi, world.radii, a, b, n, scratch)
                assert np.float64(got).tobytes() == np.float64(want).tobytes(), (a, b, n)
                signs.add(bool(want < 0.0))
    assert signs == {True, False}  # overlaps and gaps both met
