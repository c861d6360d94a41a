"""Compiled arm-arm distance and sight-line tests between the cell's link capsules.

Why compiled: every link of every arm is a capsule (geometry.link_capsules), and FCL's
capsule-capsule distance is the closest-points-of-two-segments formula minus the radii. Asked
through FCL, each pair of neighbouring arms costs a python round trip, a tree update per moved
arm and a manager-to-manager query; a cold step (poses never seen before) spent 70-80 % of its
time there. Here one call takes every slot and arm: the same broadphase (box gaps, nearest box
first, stop once the next box is farther than the best distance), then the exact segment
distances. FCL stays the reference (tests compare the two) and the path for obstacles.
Sphere links (zero-length segments) arrive with both end points at the centre.
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
NL = 6
EPS = 1e-18  # squared segment length below which a segment is a point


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
    """Minimum surface distance between arm a's and arm b's links in slot n (< 0: overlap)."""
    best = np.inf
    for i in range(NL):
        for j in range(NL):
            d = segment_distance(p0[a, n, i], p1[a, n, i], p0[b, n, j], p1[b, n, j])
            d -= radius[a, i] + radius[b, j]
            if d < best:
                best = d
    return best


@nb.njit(**JIT)
def arm_clearances(p0, p1, radius, gap, cap):
    """Clearance (A, N) of every arm to the nearest other arm, capped at cap, from link
    segments p0, p1 (A, N, 6, 3), radii (A, 6) and box gaps (A, A, N) (diagonal inf).
    Second value: arm pairs whose exact distance was computed (each once per slot)."""
    A, N = p0.shape[0], p0.shape[1]
    out = np.full((A, N), cap)
    known = np.empty((A, A))
    pairs = 0
    for n in range(N):
        known[:] = np.nan
        for a in range(A):
            row = gap[a, :, n]
            best = cap
            for b in np.argsort(row):
                if row[b] >= best:
                    break
                if np.isnan(known[a, b]):
                    d = max(_arm_pair(p0, p1, radius, a, b, n), 0.0)
                    known[a, b] = d
                    known[b, a] = d
                    pairs += 1
                best = min(best, known[a, b])
            out[a, n] = best
    return out, pairs


@nb.njit(**JIT)
def beams_blocked(tracker, tool, p0, p1, radius, beam_hits, beam_radius):
    """occluded (A, N): the beam tracker -> tool[a, n] (a capsule of beam_radius) meets a
    link of an arm b with beam_hits[a, b, n] (its box is on the beam's path)."""
    A, N = tool.shape[0], tool.shape[1]
    out = np.zeros((A, N), dtype=np.bool_)
    for a in range(A):
        for n in range(N):
            for b in range(A):
                if not beam_hits[a, b, n]:
                    continue
                for j in range(NL):
                    d = segment_distance(tracker, tool[a, n], p0[b, n, j], p1[b, n, j])
                    if d - (beam_radius + radius[b, j]) < 0.0:
                        out[a, n] = True
                        break
                if out[a, n]:
                    break
    return out
