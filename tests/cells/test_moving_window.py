"""The re-solve window: at zero length it is the plain filter bit for bit; over the whole
history with no process noise it is the batch MAP estimate; resets keep other arms' windows."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.cell_batch_mdp import pad_batches
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.moving_window import MovingWindow
from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.cells.steered_ekf import EkfTuning, SteeredEKF, Steering
from fleetcal.cells.steered_mdp import steering
from fleetcal.policies.problem import problem_for

ROOT = Path(__file__).resolve().parents[2]
STEPS = 8


def _filter(sim: CellSimulation, tuning: EkfTuning) -> SteeredEKF:
    pb = problem_for(sim, 0)
    mask = np.zeros((1, 39), bool)
    mask[0, pb.identifiable] = True
    return SteeredEKF(
        ArmStack(sim.arms[:1]),
        mask,
        pb.prior_sigma[None],
        pb.trust_region[None],
        np.array([pb.meas_sigma_m]),
        tuning,
        None,
    )


def _batches(seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    loaded = with_overrides(load_scenario(ROOT / "scenarios" / "quickstart.yaml"), iterations=STEPS)
    sim = CellSimulation(loaded, seed)
    out = [pad_batches(sim.step().batches[:1]) for _ in range(STEPS)]
    return sim, out


def test_whole_history_without_process_noise_is_the_batch_map() -> None:
    sim, batches = _batches(2)
    still = EkfTuning(drift_length_um_per_sqrt_h=0.0, drift_angle_deg_per_sqrt_h=0.0, gate=1e9)
    ekf = _filter(sim, replace(still, window=STEPS, window_robust_um=1e9))  # no robust loss
    plain = _filter(sim, still)
    for q, p, w in batches:
        ekf.update(ekf.innovations(q, p, w, np.array([60.0])), Steering.neutral(1))
        plain.update(plain.innovations(q, p, w, np.array([60.0])), Steering.neutral(1))
    m = ekf.mask[0]
    sigma0 = np.sqrt(np.diagonal(ekf.P0[0])[m])
    q = np.concatenate([b[0] for b in batches], axis=1)
    pts = np.concatenate([b[1] for b in batches], axis=1)
    wt = np.concatenate([b[2] for b in batches], axis=1)[0] > 0
    stack, sd = ArmStack(sim.arms[:1]), np.sqrt(ekf.r_var[0])

    def residual(z: np.ndarray) -> np.ndarray:
        x = np.zeros((1, 39))
        x[0, m] = z * sigma0
        r = (pts - stack.points(x, q))[0][wt].ravel() / sd
        return np.concatenate([r, z])

    best = least_squares(residual, np.zeros(m.sum()), xtol=1e-14, ftol=1e-14).x * sigma0
    err_window = np.abs(ekf.x[0, m] - best) / sigma0
    err_plain = np.abs(plain.x[0, m] - best) / sigma0
    assert err_window.max() < 1e-3, err_window.max()
    assert err_plain.max() > 10 * err_window.max()  # the one-pass filter is not the MAP


def test_reset_rows_start_an_empty_window() -> None:
    old = MovingWindow(3, 4)
    for _ in range(6):
        old.push(
            *(np.zeros((3, 2, k)) for k in (6, 3)),
            np.ones((3, 2)),
            None,
            np.zeros((3, 5)),
            np.zeros((3, 5, 5)),
            np.ones(3),
        )
    assert old.count.tolist() == [4, 4, 4] and len(old.batches) == 4
    new = MovingWindow(3, 4)
    new.adopt(old, np.array([0, 2]))
    assert new.count.tolist() == [4, 0, 4] and len(new.batches) == 4


def test_the_fifth_action_shortens_the_window_and_zero_keeps_all_of_it() -> None:
    assert steering(np.zeros((2, 4))).window_scale is None
    s = steering(np.array([[0, 0, 0, 0, -1.0], [0, 0, 0, 0, 0.0], [0, 0, 0, 0, 0.7]]))
    np.testing.assert_allclose(s.window_scale * 40, [1.0, 40.0, 40.0])


def test_window_lengths_follow_the_steering_and_the_episode() -> None:
    sim, batches = _batches(3)
    ekf = _filter(sim, EkfTuning(window=40))
    q, p, w = batches[0]
    ekf.update(ekf.innovations(q, p, w, np.array([60.0])), Steering.neutral(1))
    assert ekf.window.count.tolist() == [1]
    half = Steering.neutral(1)
    half.window_scale = np.array([0.5])
    for q, p, w in batches[1:]:
        ekf.update(ekf.innovations(q, p, w, np.array([60.0])), half)
    assert ekf.window.count.tolist() == [STEPS]
    assert ekf._window_lengths(half).tolist() == [STEPS]  # 20 asked, 8 held
    half.window_scale = np.array([0.05])
    assert ekf._window_lengths(half).tolist() == [2]


def test_a_forget_fades_the_batches_before_it_and_the_arrival_cost() -> None:
    win = MovingWindow(1, 8)
    for beta in (0.0, 0.0, 1.0, 0.5):
        win.push(
            np.zeros((1, 2, 6)),
            np.zeros((1, 2, 3)),
            np.ones((1, 2)),
            None,
            np.zeros((1, 2)),
            np.eye(2)[None] * 1e-6,
            np.zeros(1),
            np.array([beta]),
        )
    P0 = np.eye(2)[None]
    _, _, _, fade, _, _, P_a = win.problem(np.array([4]), np.zeros((1, 2, 2)), P0)
    np.testing.assert_array_equal(fade[0], [0, 0, 0, 0, 0.5, 0.5, 1, 1])
    np.testing.assert_array_equal(P_a, P0)  # everything before the full forget is forgotten
    _, _, _, fade, _, _, P_a = win.problem(np.array([1]), np.zeros((1, 2, 2)), P0)
    np.testing.assert_array_equal(fade[0, -2:], [1, 1])
    np.testing.assert_array_equal(P_a, np.eye(2)[None] * 1e-6)  # no forget after it


def test_forget_now_lets_the_window_follow_a_jump() -> None:
    """After a jump the window's old batches pull the estimate back to the old state; a full
    forget at the jump drops them, as it resets the filter's covariance."""
    sim, before = _batches(4)
    _, after = _batches(5)  # another arm's truth, 0.5 mm higher: a jump of millimetres
    shift = np.array([0.0, 0.0, 0.5e-3])
    errors = {}
    for beta in (0.0, 1.0):
        ekf = _filter(sim, EkfTuning(window=40))
        for q, p, w in before:
            ekf.update(ekf.innovations(q, p, w, np.array([60.0])), Steering.neutral(1))
        for k, (q, p, w) in enumerate(after[:3]):
            steer = Steering.neutral(1)
            steer.forget = np.array([beta if k == 0 else 0.0])
            ekf.update(ekf.innovations(q, p + shift * w[..., None], w, np.array([60.0])), steer)
        q, p, w = after[3]
        sq = ((ekf.predict(q) - p - shift) ** 2).sum(axis=2) * w
        errors[beta] = float(np.sqrt(sq.sum() / w.sum())) * 1e3
    assert errors[1.0] < 0.5 < 4.0 < errors[0.0], errors


def test_the_kept_join_equals_joining_the_batches_afresh() -> None:
    """The window keeps its batches joined as they come and go (sizes changing, the window
    full and sliding); every re-solve problem equals one built from the batches anew."""
    rng = np.random.default_rng(4)
    win = MovingWindow(2, 5)
    P0 = np.eye(3)[None].repeat(2, axis=0)
    Q = 1e-3 * P0
    for step in range(12):
        m = int(rng.integers(1, 5))
        win.push(
            rng.normal(size=(2, m, 6)),
            rng.normal(size=(2, m, 3)),
            (rng.random((2, m)) > 0.2).astype(float),
            rng.normal(size=(2, m, 6)),
            rng.normal(size=(2, 3)),
            P0 * rng.random(),
            rng.random(2),
            rng.random(2) * 0.3,
        )
        if step < 2:
            continue  # the join starts at the first re-solve and is kept from then on
        L = np.minimum(rng.integers(1, 6, size=2), win.count)
        kept = win.problem(L, Q, P0)
        fresh = MovingWindow(2, 5)
        fresh.batches, fresh.count = win.batches, win.count
        for got, want in zip(kept, fresh.problem(L, Q, P0), strict=True):
            np.testing.assert_array_equal(got, want)
