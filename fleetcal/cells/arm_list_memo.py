"""Values that depend on nothing but a cell's mounted arms, kept across its episodes.

A reset rebuilds the simulation from its seed, and part of what it built every episode was
a pure function of the arms: the twin's layout digests and nominal tables, the stacked DH
tables and candidate columns of the identifiability analysis. A scenario's arms are the
same objects in every episode (`LoadedScenario.arms`), so those values are kept per list
of arm objects, by identity: an edited geometry is a new ArmGeometry (it is frozen), hence
a new entry.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence

from fleetcal.cells.kinematics import ArmGeometry

MEMO_LISTS = 32  # arm lists kept, least recently used dropped first

_memo: OrderedDict[tuple[int, ...], tuple[tuple[ArmGeometry, ...], dict]] = OrderedDict()


def arms_memo(arms: Sequence[ArmGeometry]) -> dict:
    """A dict private to this sequence of arm objects (the same objects in the same order).
    The entry holds the arms, so no other list can take their ids while it lives."""
    key = tuple(map(id, arms))
    hit = _memo.get(key)
    if hit is not None and all(a is b for a, b in zip(hit[0], arms, strict=True)):
        _memo.move_to_end(key)
        return hit[1]
    entry: tuple[tuple[ArmGeometry, ...], dict] = (tuple(arms), {})
    _memo[key] = entry
    if len(_memo) > MEMO_LISTS:
        _memo.popitem(last=False)
    return entry[1]


__all__ = ["MEMO_LISTS", "arms_memo"]
