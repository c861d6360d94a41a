"""The steered EKF at neutral steering is the default EKF (policies/kalman.py), arm by arm,
and its steering knobs do what they say."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.cells.steered_ekf import EkfTuning, SteeredEKF, Steering
from fleetcal.policies.kalman import KalmanCalibrator
from fleetcal.policies.problem import problem_for

ROOT = Path(__file__).resolve().parents[2]


def _filters(sim: CellSimulation) -> tuple[SteeredEKF, list[KalmanCalibrator]]:
    pbs = [problem_for(sim, a) for a in range(sim.n_arms)]
    mask = np.zeros((sim.n_arms, 39), bool)
    for a, pb in enumerate(pbs):
        mask[a, pb.identifiable] = True
    ekf = SteeredEKF(
        ArmStack(sim.arms),
        mask,
        np.stack([pb.prior_sigma for pb in pbs]),
        np.stack([pb.trust_region for pb in pbs]),
        np.array([pb.meas_sigma_m for pb in pbs]),
    )
    cals = []
    for pb in pbs:
        cal = KalmanCalibrator()
        cal.reset(pb)
        cals.append(cal)
    return ekf, cals


@pytest.mark.parametrize("name", ["joint_fault.yaml", "multi_robot_cell.yaml"])
def test_neutral_steering_is_the_default_ekf(name: str) -> None:
    loaded = with_overrides(load_scenario(ROOT / "scenarios" / name), iterations=30)
    sim = CellSimulation(loaded, 3)
    ekf, cals = _filters(sim)
    worst = 0.0
    for _ in range(30):
        out = sim.step()
        ctx = contexts_for(sim, out)
        q, p, w = pad_batches(out.batches)
        inn = ekf.innovations(q, p, w, np.array([c.period_s for c in ctx]))
        ekf.update(inn, Steering.neutral(sim.n_arms))
        for a, cal in enumerate(cals):
            x = cal.update(out.batches[a], ctx[a])
            worst = max(worst, float(np.max(np.abs(x - ekf.x[a]))))
            idx = cal.problem.identifiable
            assert np.allclose(ekf.P[a][np.ix_(idx, idx)], cal.P, rtol=1e-9, atol=1e-18)
    assert worst < 1e-12, worst
    assert np.any(ekf.x != 0.0)


def test_forget_resets_covariance_and_q_scale_inflates_it() -> None:
    loaded = with_overrides(load_scenario(ROOT / "scenarios" / "joint_fault.yaml"), iterations=8)
    sim = CellSimulation(loaded, 0)
    ekf, _ = _filters(sim)
    for _ in range(6):
        out = sim.step()
        q, p, w = pad_batches(out.batches)
        ekf.update(ekf.innovations(q, p, w, np.array([60.0])), Steering.neutral(1))
    shrunk = ekf.std_ratio()[0][ekf.mask[0]]
    assert np.median(shrunk) < 0.5
    P_before = ekf.P.copy()
    none = np.zeros((1, 1, 6)), np.zeros((1, 1, 3)), np.zeros((1, 1))
    inn = ekf.innovations(*none, np.array([60.0]))
    ekf.update(inn, Steering(np.array([100.0]), np.ones(1), np.ones(1), np.zeros(1)))
    grown = np.diagonal(ekf.P[0]) - np.diagonal(P_before[0])
    assert np.allclose(grown, 100.0 * np.diagonal(ekf.Q[0]))
    ekf.update(inn, Steering(np.ones(1), np.ones(1), np.ones(1), np.ones(1)))
    assert np.allclose(
        ekf.std_ratio()[0][ekf.mask[0]],
        np.sqrt(1 + np.diagonal(ekf.Q[0])[ekf.mask[0]] / np.diagonal(ekf.P0[0])[ekf.mask[0]]),
    )


def test_tuning_defaults_match_the_classic_ekf() -> None:
    cal, t = KalmanCalibrator(), EkfTuning()
    assert cal.gate == t.gate and cal.iterations == t.iterations and cal.period_s == t.period_s
    assert cal.model_sigma == pytest.approx(t.model_sigma_um * 1e-6, rel=0, abs=0)


def test_a_fading_memory_is_steered_around_its_base() -> None:
    """With a tuning that forgets b per update, zero action forgets b, "forget more" u
    compounds with it and "forget less" d withholds that fraction of it; with b = 0 the
    steering's forget passes through unchanged (the shipped policy's filter)."""
    loaded = with_overrides(load_scenario(ROOT / "scenarios" / "joint_fault.yaml"), iterations=2)
    sim = CellSimulation(loaded, 0)
    pb = problem_for(sim, 0)
    mask = np.zeros((1, 39), bool)
    mask[0, pb.identifiable] = True
    args = (ArmStack(sim.arms), mask, pb.prior_sigma[None], pb.trust_region[None], np.ones(1))
    fading = SteeredEKF(*args, tuning=EkfTuning(forget=0.2))
    plain = SteeredEKF(*args)

    def steer(up: float, down: float) -> Steering:
        s = Steering.neutral(1)
        s.forget, s.forget_down = np.full(1, up), np.full(1, down)
        return s

    assert fading._forget(steer(0.0, 0.0))[0] == 0.2
    assert fading._forget(steer(0.0, 1.0))[0] == 0.0
    assert fading._forget(steer(0.0, 0.5))[0] == pytest.approx(0.1)
    assert 1 - fading._forget(steer(0.5, 0.0))[0] == pytest.approx(0.8 * 0.5)
    assert plain._forget(steer(0.3, 0.7))[0] == 0.3
