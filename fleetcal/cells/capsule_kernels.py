"""Compiled arm-arm distance and sight-line tests between the cell's link capsules.

Why compiled: every link of every arm is a capsule (geometry.link_capsules), and FCL's
capsule-capsule distance is the closest-points-of-two-segments formula minus the radii. Asked
through FCL, each pair of neighbouring arms costs a python round trip, a tree update per moved
arm and a manager-to-manager query; a cold step (poses never seen before) spent 70-80 % of its
time there. Here one call (check_arms) takes every slot and arm: link boxes, the same
broadphase (box gaps, nearest box first, stop once the next box is farther than the best
distance), the exact segment distances, and slab tests that pick which beams need an exact
test. FCL stays the reference (tests compare the two) and the path for obstacles.
Sphere links (zero-length segments) arrive with both end points at the centre.
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
NL = 6
EPS = 1e-18  # squared segment length below which a segment is a point
#: How far a link pair's lower bound must exceed the best distance to be skipped: far above
#: the rounding of either (ulps of a metre), far below any clearance that matters.
PRUNE_MARGIN_M = 1e-6


@nb.njit(**{**JIT, "inline": "always"})
def segment_distance(p, q, r, s) -> float:
    """Distance between segments [p, q] and [r, s] (closest points, Ericson 5.1.9)."""
    d1x, d1y, d1z = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    d2x, d2y, d2z = s[0] - r[0], s[1] - r[1], s[2] - r[2]
    rx, ry, rz = p[0] - r[0], p[1] - r[1], p[2] - r[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= EPS and e <= EPS:
        sc, tc = 0.0, 0.0
    elif a <= EPS:
        sc, tc = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= EPS:
            sc, tc = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            sc = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 0.0 else 0.0
            tc = (b * sc + f) / e
            if tc < 0.0:
                tc = 0.0
                sc = min(max(-c / a, 0.0), 1.0)
            elif tc > 1.0:
                tc = 1.0
                sc = min(max((b - c) / a, 0.0), 1.0)
    wx = rx + d1x * sc - d2x * tc
    wy = ry + d1y * sc - d2y * tc
    wz = rz + d1z * sc - d2z * tc
    return np.sqrt(wx * wx + wy * wy + wz * wz)


@nb.njit(**{**JIT, "inline": "always"})
def _arm_pair(p0, p1, radius, a, b, n) -> float:
    """Minimum surface distance between arm a's and arm b's links in slot n (< 0: overlap).
    Call it with a < b: the closest-points formula is not bitwise symmetric, and one order
    makes every pair's distance independent of which arm's search reached it first."""
    best = np.inf
    for i in range(NL):
        for j in range(NL):
            d = segment_distance(p0[a, n, i], p1[a, n, i], p0[b, n, j], p1[b, n, j])
            d -= radius[a, i] + radius[b, j]
            if d < best:
                best = d
    return best


@nb.njit(**{**JIT, "inline": "always"})
def _arm_pair_pruned(p0, p1, seg_lo, seg_hi, radius, a, b, n, gap2) -> float:
    """_arm_pair's answer, bitwise, from fewer exact distances. A link pair's segment-box gap
    minus the radii is a lower bound of its distance: the pair of least gap goes first, then
    every pair whose bound could still beat the best (PRUNE_MARGIN_M keeps rounding out of
    it; gaps compared squared, no root). Ties keep the lower pair index, as _arm_pair's
    first-minimum scan does; a NaN distance never becomes the best, so it prunes nothing
    either. gap2: scratch (NL * NL)."""
    first = 0
    for i in range(NL):
        for j in range(NL):
            k = i * NL + j
            g = _box_gap2(seg_lo[a, n, i], seg_hi[a, n, i], seg_lo[b, n, j], seg_hi[b, n, j])
            gap2[k] = g
            if g < gap2[first]:
                first = k
    best, best_k = np.inf, NL * NL
    for step in range(NL * NL + 1):
        k = first if step == 0 else step - 1
        i, j = k // NL, k % NL
        if step > 0:
            if k == first:
                continue
            # the bound beats the best by the margin: a gap above t, or t below zero
            t = best + radius[a, i] + radius[b, j] + PRUNE_MARGIN_M  # best is never NaN
            if t < 0.0 or gap2[k] > t * t:
                continue
        d = segment_distance(p0[a, n, i], p1[a, n, i], p0[b, n, j], p1[b, n, j])
        d -= radius[a, i] + radius[b, j]
        if d < best or (d == best and k < best_k):
            best, best_k = d, k
    return best


@nb.njit(**{**JIT, "inline": "always"})
def _box_gap2(lo_a, hi_a, lo_b, hi_b) -> float:
    """Squared Euclidean gap between two axis-aligned boxes (0 if they touch)."""
    s = 0.0
    for k in range(3):
        e = max(lo_b[k] - hi_a[k], lo_a[k] - hi_b[k], 0.0)
        s += e * e
    return s


@nb.njit(**{**JIT, "inline": "always"})
def _box_gap(lo_a, hi_a, lo_b, hi_b) -> float:
    """Euclidean gap between two axis-aligned boxes (0 if they touch)."""
    return np.sqrt(_box_gap2(lo_a, hi_a, lo_b, hi_b))


@nb.njit(**{**JIT, "inline": "always"})
def _segment_meets_box(start, end, lo, hi, pad) -> bool:
    """Does the segment start -> end meet the box [lo - pad, hi + pad]? (slab test)"""
    t_in, t_out = 0.0, 1.0
    for k in range(3):
        d = end[k] - start[k]
        a, b = lo[k] - pad, hi[k] + pad
        if d == 0.0:
            if start[k] < a or start[k] > b:
                return False
        else:
            t0, t1 = (a - start[k]) / d, (b - start[k]) / d
            if t0 > t1:
                t0, t1 = t1, t0
            t_in, t_out = max(t_in, t0), min(t_out, t1)
            if t_in > t_out:
                return False
    return True


@nb.njit(**JIT)
def check_arms(origins, sphere, radius, tool, tracker, beam_radius, cap, obs_lo, obs_hi):
    """The whole arm-arm part of CollisionWorld.check for frames origins (A, N, 7, 3) (links
    j = segments origins[j] -> origins[j + 1], sphere links at their centre), radii (A, 6),
    tool points (A, N, 3): clearance (A, N) to the nearest other arm (capped), occluded
    (A, N) by another arm, the gap from each arm's box to the nearest obstacle box (A, N),
    whether each beam's path meets an obstacle box (A, N), and the counts of exact arm-pair
    distances and beam-arm tests."""
    A, N = origins.shape[0], origins.shape[1]
    p0 = np.empty((A, N, NL, 3))
    p1 = np.empty((A, N, NL, 3))
    seg_lo = np.empty((A, N, NL, 3))  # each link's segment box, radius not included
    seg_hi = np.empty((A, N, NL, 3))
    lo = np.empty((A, N, 3))
    hi = np.empty((A, N, 3))
    for a in range(A):
        for n in range(N):
            lo[a, n] = np.inf
            hi[a, n] = -np.inf
            for j in range(NL):
                r = radius[a, j]
                for k in range(3):
                    u, v = origins[a, n, j, k], origins[a, n, j + 1, k]
                    lo[a, n, k] = min(lo[a, n, k], min(u, v) - r)
                    hi[a, n, k] = max(hi[a, n, k], max(u, v) + r)
                    if sphere[a, j]:
                        u = v = 0.5 * (u + v)
                    p0[a, n, j, k], p1[a, n, j, k] = u, v
                    seg_lo[a, n, j, k], seg_hi[a, n, j, k] = min(u, v), max(u, v)
    clear = np.full((A, N), cap)
    occluded = np.zeros((A, N), dtype=np.bool_)
    obs_gap = np.full((A, N), np.inf)
    beam_obs = np.zeros((A, N), dtype=np.bool_)
    known = np.empty((A, A))
    gap = np.empty(A)
    beam_lo, beam_hi = np.empty(3), np.empty(3)
    bound = np.empty(NL * NL)
    pairs = beams = 0
    for n in range(N):
        known[:] = np.nan
        for a in range(A):
            for b in range(A):
                gap[b] = np.inf if b == a else _box_gap(lo[a, n], hi[a, n], lo[b, n], hi[b, n])
            best = cap
            # Nearest box first, stop once the next is farther than the best distance: a few
            # selections, not a sort of every arm (the minimum does not depend on the order).
            for _ in range(A):
                b = np.argmin(gap)
                if gap[b] >= best:
                    break
                gap[b] = np.inf
                if np.isnan(known[a, b]):
                    lo_ab, hi_ab = min(a, b), max(a, b)
                    d = _arm_pair_pruned(p0, p1, seg_lo, seg_hi, radius, lo_ab, hi_ab, n, bound)
                    d = max(d, 0.0)
                    known[a, b] = d
                    known[b, a] = d
                    pairs += 1
                best = min(best, known[a, b])
            clear[a, n] = best
            for o in range(obs_lo.shape[0]):
                obs_gap[a, n] = min(
                    obs_gap[a, n], _box_gap(lo[a, n], hi[a, n], obs_lo[o], obs_hi[o])
                )
                if _segment_meets_box(tracker, tool[a, n], obs_lo[o], obs_hi[o], beam_radius):
                    beam_obs[a, n] = True
            for k in range(3):  # the beam's own box: most arms' boxes are nowhere near it
                beam_lo[k] = min(tracker[k], tool[a, n, k]) - beam_radius
                beam_hi[k] = max(tracker[k], tool[a, n, k]) + beam_radius
            for b in range(A):
                if b == a or occluded[a, n]:
                    continue
                if _box_gap2(beam_lo, beam_hi, lo[b, n], hi[b, n]) > 0.0:  # as the root is
                    continue
                if not _segment_meets_box(tracker, tool[a, n], lo[b, n], hi[b, n], beam_radius):
                    continue
                beams += 1
                for j in range(NL):
                    d = segment_distance(tracker, tool[a, n], p0[b, n, j], p1[b, n, j])
                    if d - (beam_radius + radius[b, j]) < 0.0:
                        occluded[a, n] = True
                        break
    return clear, occluded, obs_gap, beam_obs, pairs, beams
