"""The memory bank: scores and features on plain data; the bank on the real twin reports one
member's estimate, and its members are the classic filters bit for bit."""

import numpy as np
import pytest

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.kinematics import identification_jacobian, tool_positions
from fleetcal.cells.metrics import e_rms_mm
from fleetcal.cells.params import N_PARAMS, index
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.memory_bank import (
    BANK_FORGETS,
    N_MEMBERS,
    REFERENCE,
    SCORE_CLIP_M,
    SCORE_FEATURE_DIM,
    WARMUP,
    BankScores,
    batch_score,
    estimate_parting,
    explained_fractions,
    neighbour_means,
)
from fleetcal.policies.problem import problem_for
from fleetcal.policies.registry import make_calibrator

CTX = IterationContext(iteration=5, horizon=40, temperature_change_K=2.0, payload_fraction=0.5)


def test_batch_score_clips_each_point():
    pts = np.zeros((4, 3))
    pred = np.zeros((4, 3))
    pred[0] = [1.0, 0.0, 0.0]  # a 1 m outlier
    pred[1] = [1e-4, 0.0, 0.0]
    assert batch_score(pred, pts) == pytest.approx((SCORE_CLIP_M**2 + 1e-8) / 4)


def test_rule_waits_then_picks_the_lowest_ewma():
    s = BankScores(4)
    low = np.array([4.0, 3.0, 2.0, 1.0]) * 1e-8
    for _ in range(WARMUP):
        s.observe(low)
        assert s.rule_choice() == REFERENCE
    s.observe(low)
    assert s.rule_choice() == 3
    for _ in range(30):  # member 0 becomes the better predictor
        s.observe(np.array([0.5, 3.0, 2.0, 1.0]) * 1e-8)
    assert s.rule_choice() == 0


def test_ewma_holds_through_updates_without_points():
    s = BankScores(4)
    s.observe(np.array([1.0, 2.0, 3.0, 4.0]) * 1e-8)
    before = s.features(CTX, 8, None)
    s.observe(None)
    after = s.features(CTX, 8, None)
    n = len(BANK_FORGETS) + 1
    assert np.array_equal(before[: 3 * n], after[: 3 * n])  # the EWMA blocks
    assert not after[3 * n : 3 * n + len(BANK_FORGETS)].any()  # no raw scores this time


def test_features_layout():
    s = BankScores()  # the selector's members: the four forgets, the tracker, the refit
    assert s.members == N_MEMBERS == len(BANK_FORGETS) + 2
    s.observe(2.0 ** np.arange(N_MEMBERS) * 1e-8)
    f = s.features(CTX, 4, None)
    assert f.shape == (SCORE_FEATURE_DIM,) and f.dtype == np.float32
    assert f[REFERENCE] == 0.0  # relative to the reference member
    assert f[0] == pytest.approx(np.log(0.25), rel=1e-3)  # the logs carry a 1e-12 floor
    assert f[-1] == 0.0 and not f[-N_MEMBERS - 1 : -1].any()  # no neighbours
    g = s.features(CTX, 4, np.array([0.1, 0.2, 0.0, -0.1, 0.3]))
    assert g[-1] == 1.0 and g[-6] == pytest.approx(0.1)


def test_neighbour_means_leave_the_arm_out():
    r = [np.array([1.0, 0.0]), np.array([3.0, 0.0]), np.array([5.0, 3.0])]
    m = neighbour_means(r)
    assert np.allclose(m[0], [4.0, 1.5]) and np.allclose(m[2], [2.0, 0.0])
    assert neighbour_means([np.zeros(2)]) == [None]


@pytest.fixture(scope="module")
def fault():
    return load_scenario("scenarios/suite/joint_fault_ur5.yaml")


def test_bank_reports_its_choice_and_its_members_are_the_classics(fault):
    """The reference member is mhe_fading bit for bit and the forget-0 member mhe_elastic;
    the bank reports the chosen member's estimate, and forgets faster after the fault."""
    fading = run_episode(fault, CalibratorEntry(name="f", kind="mhe_fading"), 0).trace_mm[0]
    plain = run_episode(fault, CalibratorEntry(name="m", kind="mhe_elastic"), 0).trace_mm[0]
    bank = run_episode(fault, CalibratorEntry(name="mhe_bank", kind="mhe_bank"), 0).trace_mm[0]
    cal = make_calibrator("mhe_bank", {})
    sim = CellSimulation(fault, 0)
    cal.reset(problem_for(sim, 0))
    chosen, ref, zero, reported = [], [], [], []
    for _ in range(fault.scenario.iterations):
        out = sim.step()
        x = cal.update(out.batches[0], contexts_for(sim, out)[0])
        assert cal.members == len(BANK_FORGETS)  # mhe_bank's rule: the forgets only
        assert np.array_equal(x, cal.bank.x[cal.chosen])
        chosen.append(cal.chosen)
        payload = float(out.payload_declared_kg[0])
        err = [
            e_rms_mm(out.validation_truth[0], cal.predict_member(j, sim.validation_q[0], payload))
            for j in range(cal.members)
        ]
        ref.append(err[REFERENCE])
        zero.append(err[0])
        reported.append(err[cal.chosen])
    assert np.array_equal(ref, fading[1:]) and np.array_equal(zero, plain[1:])
    assert np.array_equal(reported, bank[1:])
    assert chosen[:WARMUP] == [REFERENCE] * WARMUP
    fault_at = 20  # the suite's step fault: a forgetting member predicts the batches after it
    assert max(BANK_FORGETS[c] for c in chosen[fault_at:]) > BANK_FORGETS[REFERENCE]


def test_estimate_parting_tells_offsets_from_lengths():
    """A member that parts from the reference in a joint offset shows in the offset group
    only, one that parts in a length in the length group only; the reference never shows."""
    x = np.zeros((len(BANK_FORGETS), N_PARAMS))
    assert not estimate_parting(x).any()
    x[0, index(1, "dtheta")] = 1e-3  # member 0: a 0.06 deg offset on joint 2
    x[3, index(2, "da")] = 1e-4  # member 3: a 0.1 mm link length
    x[REFERENCE, 36] = 0.0
    f = estimate_parting(x).reshape(3, len(BANK_FORGETS) - 1)  # groups x other members
    assert f[0, 0] > 0 and not f[1:, 0].any()  # member 0: offsets only
    assert f[2, 2] > 0 and not f[:2, 2].any()  # member 3 (third of the others): lengths only
    assert not f[:, 1].any()  # member 1 equals the reference


def test_explained_fractions_tell_a_step_fault_from_noise(fault):
    """A joint-offset step's residual lies in the offsets' columns; a burst's noise does not
    (six columns of 24 equations explain about a quarter of it)."""
    problem = problem_for(CellSimulation(fault, 0), 0)
    q = np.random.default_rng(0).uniform(-1.5, 1.5, (8, 6))
    nominal = np.zeros(N_PARAMS)
    J = identification_jacobian(problem.geom, nominal, q)[0].reshape(-1, N_PARAMS)
    x = nominal.copy()
    x[index(1, "dtheta")] = np.deg2rad(0.1)
    r = tool_positions(problem.geom, x, q)[0] - tool_positions(problem.geom, nominal, q)[0]
    offsets, _, _ = explained_fractions(r.reshape(-1), J, problem.identifiable)
    assert offsets > 0.99
    noise = np.random.default_rng(1).normal(0.0, 2e-4, 24)
    assert explained_fractions(noise, J, problem.identifiable)[0] < 0.6
    assert not explained_fractions(np.zeros(24), J, problem.identifiable).any()


def test_jumps_are_steps_over_the_score_ewma():
    """A fault shows as a step of the scores over their EWMA; the first batch and a batch with
    no points show none."""
    s = BankScores(4)
    s.observe(np.array([1.0, 2.0, 4.0, 8.0]) * 1e-8)
    assert not s.jumps().any()
    s.observe(np.array([1.0, 2.0, 4.0, 8.0]) * 1e-8 * np.array([1.0, 1.0, 1.0, 20.0]))
    j = s.jumps() * 3
    assert j[:3] == pytest.approx(0.0, abs=1e-6) and j[3] == pytest.approx(np.log(20.0), rel=1e-4)
    assert j[-1] == pytest.approx(np.log(20.0), rel=1e-4)  # the largest
    s.observe(None)
    assert not s.jumps().any()


def test_fit_is_the_score_after_over_before():
    """A member that explains the batch it took scores lower on it afterwards (a fault); one
    that cannot stays (a burst); no points, no fit."""
    s = BankScores(4)
    assert not s.fit(None).any()
    before = np.array([1.0, 2.0, 4.0, 8.0]) * 1e-8
    s.observe(before)
    f = s.fit(before * np.array([1.0, 0.5, 0.1, 1.0])) * 3
    assert f[0] == pytest.approx(0.0, abs=1e-6) and f[3] == pytest.approx(0.0, abs=1e-6)
    assert f[2] == pytest.approx(np.log(0.1), rel=1e-4) and f[1] < 0 and f.dtype == np.float32
    s.observe(None)
    assert not s.fit(before).any()
