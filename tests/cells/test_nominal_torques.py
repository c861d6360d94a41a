"""The nominal arm's holding torques: the replica count and the answer memo change nothing."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import nominal_torques as nt
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import load_robot
from fleetcal.cells.twin_model import TwinModel


def _rotation(yaw: float, roll: float) -> np.ndarray:
    cy, sy, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ rx


def _geom(
    name: str,
    base: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rotation: np.ndarray | None = None,
) -> ArmGeometry:
    rot = np.eye(3) if rotation is None else rotation
    return ArmGeometry(load_robot(name), np.array(base, float), rot)


def _full_model_torques(geom: ArmGeometry, q: np.ndarray, payload_kg: float) -> np.ndarray:
    """The torques as computed before the replica counts: one 64-replica model."""
    twin = TwinModel([geom], nt.TORQUE_SLOTS)
    twin.set_payloads(np.array([payload_kg]))
    padded = np.zeros((1, nt.TORQUE_SLOTS, 6))
    padded[0, : len(q)] = q
    return twin.joint_torques(padded)[0, : len(q)]


@pytest.mark.parametrize("robot", ["ur5", "irb120"])
@pytest.mark.parametrize("n", [1, 8, 9, 40, 64, 70])
@pytest.mark.parametrize("tilted", [False, True])
def test_every_replica_count_gives_the_64_replica_torques_bitwise(
    robot: str, n: int, tilted: bool
) -> None:
    nt._ANSWERS.clear()
    rot = _rotation(0.7, 0.4) if tilted else None
    q = np.random.default_rng(n).uniform(-3.0, 3.0, (n, 6))
    got = nt.NominalTorques(_geom(robot, rotation=rot))(q, 2.5)
    want = np.concatenate(
        [
            _full_model_torques(_geom(robot, rotation=rot), q[s : s + 64], 2.5)
            for s in range(0, n, 64)
        ]
    )
    assert got.shape == (n, 6)
    np.testing.assert_array_equal(got, want)


def test_a_repeated_question_is_answered_from_the_memo_and_cannot_be_poisoned() -> None:
    nt._ANSWERS.clear()
    torques = nt.NominalTorques(_geom("ur5"))
    q = np.random.default_rng(0).uniform(-2.0, 2.0, (8, 6))
    first = torques(q, 1.0)
    first[:] = 0.0  # a caller that writes into its answer
    again = torques(q.copy(), 1.0)
    again[:] = 0.0  # and one that writes into an answer from the memo
    again = torques(q.copy(), 1.0)
    assert len(nt._ANSWERS) == 1
    np.testing.assert_array_equal(again, _full_model_torques(_geom("ur5"), q, 1.0))
    other_payload = torques(q, 3.0)
    assert len(nt._ANSWERS) == 2 and not np.array_equal(other_payload, again)


def test_the_memo_is_bounded() -> None:
    nt._ANSWERS.clear()
    torques = nt.NominalTorques(_geom("irb120"))
    rng = np.random.default_rng(1)
    for _ in range(nt.TORQUE_MEMO + 5):
        torques(rng.uniform(-1.0, 1.0, (2, 6)), 0.0)
    assert len(nt._ANSWERS) == nt.TORQUE_MEMO


def test_a_placed_arm_keeps_its_own_model() -> None:
    """lm_elastic's torques come from the arm where it stands, not from the shared model at
    the origin: the two agree to rounding, and each matches its own full model bitwise."""
    nt._ANSWERS.clear()
    placed = _geom("ur5", (1.3, -0.4, 0.2))
    q = np.random.default_rng(2).uniform(-2.0, 2.0, (8, 6))
    at_base = nt.NominalTorques(placed, at_origin=False)(q, 1.5)
    at_origin = nt.NominalTorques(placed)(q, 1.5)
    np.testing.assert_array_equal(at_base, _full_model_torques(placed, q, 1.5))
    np.testing.assert_array_equal(at_origin, _full_model_torques(_geom("ur5"), q, 1.5))
    np.testing.assert_allclose(at_base, at_origin, rtol=1e-9, atol=1e-9)
