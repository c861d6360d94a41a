"""A cell step's scores in one compiled pass equal the numpy functions they replaced, bit for
bit: numpy's pairwise summation order, e_rms_mm twice and every reward kind."""

import numpy as np
import pytest

from fleetcal.cells.calibration_mdp import P_MAX, REWARD_KINDS, RewardConfig
from fleetcal.cells.cell_batch_mdp import e_rms_mm, rewards, step_scores
from fleetcal.cells.mdp_kernels import pairwise_sum


def _wide(rng: np.random.Generator, shape) -> np.ndarray:
    """Values over ten decades, so a sum's rounding depends on its order."""
    return rng.standard_normal(shape) * 10.0 ** rng.uniform(-5, 5, shape)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 8, 9, 15, 16, 17, 39, 127, 128, 129, 130, 257])
def test_pairwise_sum_is_numpys_sum(n):
    rng = np.random.default_rng(n)
    for _ in range(50):
        v = _wide(rng, n + 3)
        assert pairwise_sum(v, 2, n) == np.sum(v[2 : 2 + n])


def test_pairwise_sum_of_long_vectors_and_rows():
    rng = np.random.default_rng(0)
    for n in (300, 1000, 1031, 4099):
        v = _wide(rng, n)
        assert pairwise_sum(v, 0, n) == np.sum(v)
    m = _wide(rng, (4, 61))
    rows = m.sum(axis=1)
    assert all(pairwise_sum(m[a], 0, 61) == rows[a] for a in range(4))


def test_a_plain_loop_would_fail_these_checks():
    """The checks can fail: summing in another order gives other last bits."""
    rng = np.random.default_rng(1)
    v = [_wide(rng, 40) for _ in range(20)]
    assert any(sum(x.tolist()) != np.sum(x) for x in v)


def _case(seed: int, A: int = 3, V: int = 8):
    rng = np.random.default_rng(seed)
    mask = rng.random((A, P_MAX)) < 0.6
    return dict(
        predicted=rng.normal(0.0, 0.5, (A, V, 3)),
        truth=rng.normal(0.0, 0.5, (A, V, 3)),
        next_truth=rng.normal(0.0, 0.5, (A, V, 3)),
        e_prev_mm=np.abs(rng.normal(0.0, 1.0, A)) * np.array([1.0, 1e-5, 1.0] * A)[:A],
        e_initial_mm=np.abs(rng.normal(0.0, 2.0, A)),
        actions=rng.uniform(-1.5, 1.5, (A, P_MAX)),
        mask=mask,
        excess=np.abs(rng.normal(0.0, 0.2, A)),
        skipped=rng.integers(0, 8, A),
    )


@pytest.mark.parametrize("kind", REWARD_KINDS)
@pytest.mark.parametrize("iteration", [0, 5, 39])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_step_scores_equal_the_numpy_functions(kind, iteration, seed):
    c = _case(seed, A=1 + seed * 3, V=[8, 5, 200][seed])
    cfg = RewardConfig(kind=kind, action_cost=0.013, trust_penalty=0.11, collision_penalty=0.7)
    n_meas, horizon = 8, 40
    e_new, e_next, r = step_scores(
        cfg, c["predicted"], c["truth"], c["next_truth"], c["e_prev_mm"], c["e_initial_mm"],
        c["actions"], c["mask"], c["excess"], c["skipped"], n_meas, iteration, horizon,
    )  # fmt: skip
    want_new = e_rms_mm(c["predicted"], c["truth"])
    want_next = e_rms_mm(c["predicted"], c["next_truth"])
    want_r = rewards(
        cfg, c["e_prev_mm"], want_new, c["e_initial_mm"], c["actions"], c["mask"],
        c["excess"], c["skipped"] / n_meas, iteration, horizon,
    )  # fmt: skip
    assert e_new.tobytes() == want_new.tobytes()
    assert e_next.tobytes() == want_next.tobytes()
    assert r.tobytes() == want_r.tobytes()


def test_a_nan_error_stays_nan_as_in_numpy():
    c = _case(3)
    c["predicted"][1, 0, 0] = np.nan
    cfg = RewardConfig()
    e_new, _, r = step_scores(cfg, **c, n_meas=8, iteration=3, horizon=40)
    want = rewards(cfg, c["e_prev_mm"], e_rms_mm(c["predicted"], c["truth"]),
                   c["e_initial_mm"], c["actions"], c["mask"], c["excess"],
                   c["skipped"] / 8, 3, 40)  # fmt: skip
    assert np.isnan(e_new[1]) and np.isnan(r[1])
    assert r.tobytes() == want.tobytes()
