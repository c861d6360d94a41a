"""Values that depend on nothing but a cell's mounted arms, kept across its episodes.

A reset rebuilds the simulation from its seed, and part of what it built every episode was
a pure function of the arms: the twin's layout digests and nominal tables, the stacked DH
tables and candidate columns of the identifiability analysis. A scenario's arms are the
same objects in every episode (`LoadedScenario.arms`), so those values are kept per list of
arm objects, by identity, and checked against the arms' contents on every use: the arms
are frozen dataclasses, but their arrays can still be edited in place, and such an edit
must reach the next episode as it did when everything was rebuilt.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

import numpy as np

from fleetcal.cells.kinematics import ArmGeometry

MEMO_LISTS = 32  # arm lists kept, least recently used dropped first

_memo: OrderedDict[tuple[int, ...], tuple[tuple[ArmGeometry, ...], bytes, dict]] = OrderedDict()


def arm_contents(arms: Sequence[ArmGeometry]) -> bytes:
    """Everything of the arms the memo's users read, as bytes: each robot's DH tables, signs,
    link shapes and tool (once per robot object; its parallel joints follow from alpha),
    each arm's base pose."""
    parts, robots = [], {}
    for g in arms:
        robots.setdefault(id(g.robot), g.robot)
        parts += [_bytes(g.base_position), _bytes(g.base_rotation), id(g.robot).to_bytes(8)]
    for rb in robots.values():
        parts += [_bytes(v) for v in (rb.a, rb.d, rb.alpha, rb.offset, rb.sign, rb.tool_point,
                                      rb.link_radii, rb.link_masses)]  # fmt: skip
    return b"".join(parts)


def _bytes(v: object) -> bytes:
    return v.tobytes() if isinstance(v, np.ndarray) else repr(v).encode()


def arms_memo(arms: Sequence[ArmGeometry]) -> dict:
    """A dict private to this sequence of arm objects (the same objects in the same order,
    with the same contents: an edit starts it afresh). The entry holds the arms, so no
    other list can take their ids while it lives."""
    key = tuple(map(id, arms))
    contents = arm_contents(arms)
    hit = _memo.get(key)
    if (
        hit is not None
        and hit[1] == contents
        and all(a is b for a, b in zip(hit[0], arms, strict=True))
    ):
        _memo.move_to_end(key)
        return hit[2]
    entry: tuple[tuple[ArmGeometry, ...], bytes, dict] = (tuple(arms), contents, {})
    _memo[key] = entry
    if len(_memo) > MEMO_LISTS:
        _memo.popitem(last=False)
    return entry[2]


__all__ = ["MEMO_LISTS", "arm_contents", "arms_memo"]
