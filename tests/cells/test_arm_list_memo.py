"""arm_list_memo keeps per-arm-list values across episodes: by identity, bounded, and never
serving one list's values to another."""

from __future__ import annotations

import dataclasses

import numpy as np

from fleetcal.cells import arm_list_memo
from fleetcal.cells.arm_list_memo import MEMO_LISTS, arms_memo
from fleetcal.cells.identifiability import identifiable_subset, identifiable_subsets
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import load_robot
from fleetcal.cells.twin_model import TwinModel


def test_the_same_arm_objects_share_one_entry_and_equal_copies_do_not() -> None:
    rb = load_robot("ur5")
    arms = [ArmGeometry.mounted(rb), ArmGeometry.mounted(rb, (1.0, 0.0, 0.0))]
    memo = arms_memo(arms)
    memo["x"] = 1
    assert arms_memo(list(arms)) is memo  # another list of the same objects
    assert arms_memo(arms[::-1]) is not memo  # order matters
    twins = [ArmGeometry.mounted(rb), ArmGeometry.mounted(rb, (1.0, 0.0, 0.0))]
    assert "x" not in arms_memo(twins)  # equal geometry, other objects: its own entry


def test_the_memo_is_bounded() -> None:
    rb = load_robot("ur5")
    first = [ArmGeometry.mounted(rb)]
    arms_memo(first)["x"] = 1
    for i in range(MEMO_LISTS):
        arms_memo([ArmGeometry.mounted(rb, (float(i), 0.0, 0.0))])
    assert len(arm_list_memo._memo) <= MEMO_LISTS
    assert "x" not in arms_memo(first)  # dropped, least recently used first


def test_identifiability_per_episode_poses_on_remembered_arms() -> None:
    """Episodes on one arm list (the memo's tables) give each arm's own subset, for every
    pose set and both hayati settings."""
    rng = np.random.default_rng(3)
    arms = [ArmGeometry.mounted(load_robot(m), rng.uniform(-1, 1, 3)) for m in ("ur5", "irb120")]
    for _ in range(4):
        qs = [rng.uniform(-np.pi, np.pi, (int(rng.integers(8, 30)), 6)) for _ in arms]
        for hayati in (True, False):
            got = identifiable_subsets(arms, qs, hayati)
            for g, q, sub in zip(arms, qs, got, strict=True):
                fresh = ArmGeometry(g.robot, g.base_position.copy(), g.base_rotation.copy())
                assert np.array_equal(sub, identifiable_subset(fresh, q, hayati))


def test_an_arm_edited_in_place_starts_its_entry_afresh() -> None:
    """Frozen dataclasses with writeable arrays: an edit of a base or a DH table between
    episodes reaches the next one, as when everything was rebuilt."""
    rb = load_robot("ur5")
    robot = dataclasses.replace(rb, tool_point=rb.tool_point.copy())
    arms = [ArmGeometry.mounted(robot)]
    arms_memo(arms)["x"] = 1
    arms[0].base_position[0] = 0.25
    assert "x" not in arms_memo(arms)
    arms_memo(arms)["x"] = 1
    robot.tool_point[2] += 0.01
    assert "x" not in arms_memo(arms)
    twin = TwinModel(arms, 2, any_base=True)
    assert np.allclose(twin._nominal[5], [[0.25, 0.0, 0.0]])
    assert np.allclose(twin._nominal[4], robot.tool_point[None])
    twin.release()


def test_a_twin_of_moved_arms_reads_their_own_bases() -> None:
    """A twin built for a new arm list (an edited base is a new ArmGeometry) holds that
    list's nominal tables, not the remembered ones of its predecessor."""
    rb = load_robot("ur5")
    here = TwinModel([ArmGeometry.mounted(rb)], 2, any_base=True)
    moved = TwinModel([ArmGeometry.mounted(rb, (0.5, -0.25, 0.1))], 2, any_base=True)
    assert np.allclose(here._nominal[5], [[0.0, 0.0, 0.0]])
    assert np.allclose(moved._nominal[5], [[0.5, -0.25, 0.1]])
    here.release()
    moved.release()
