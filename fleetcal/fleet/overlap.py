"""Workspace overlap from geometry: two arms overlap when their reach spheres intersect.

A 6R arm's reachable workspace is bounded by a sphere of its reach around the shoulder; if two
such spheres do not meet, the arms cannot collide while calibrating, so they may run together.
The test is done with FCL (the same library as the cell's collision world) so richer shapes can
replace the spheres later.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence


def overlapping_pairs(
    workspaces: Mapping[str, tuple[Sequence[float], float]], margin_m: float = 0.0
) -> list[tuple[str, str]]:
    """Pairs of robots whose reach spheres (base position, reach radius) intersect."""
    import fcl
    import numpy as np

    objs = {
        r: fcl.CollisionObject(
            fcl.Sphere(reach + margin_m / 2), fcl.Transform(np.asarray(b, dtype=float))
        )
        for r, (b, reach) in workspaces.items()
    }
    names = sorted(objs)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            res = fcl.CollisionResult()
            if fcl.collide(objs[a], objs[b], fcl.CollisionRequest(), res) > 0:
                out.append((a, b))
    return out
