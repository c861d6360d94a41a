"""CalibrationCell: the batched MDP equals calibration_mdp's one-agent definition, the
timeline and truncation are as documented, resets are reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells.calibration_cell import PRIV_DIM, CalibrationCell, state_dim
from fleetcal.cells.calibration_mdp import (
    OBS_DIM,
    P_MAX,
    RewardConfig,
    agent_observation,
    apply_action,
    reward,
)
from fleetcal.cells.cell_layouts import grid_cell

EXTRA_DISTURBANCES = """
disturbances:
  - {type: payload_change, start: 1, payload_kg: 3.0, robots: [r1]}
  - {type: sensor_dropout, start: 2, duration: 1, dropout_rate: 0.5}
"""


def _concat(batches) -> tuple[np.ndarray, np.ndarray]:
    if not batches:
        return np.zeros((0, 6)), np.zeros((0, 3))
    return np.concatenate([b.q for b in batches]), np.concatenate([b.points for b in batches])


@pytest.fixture(scope="module")
def loaded():
    return grid_cell(3, spacing_m=1.1, iterations=4, validation=5, extra=EXTRA_DISTURBANCES)


def test_interface(loaded) -> None:
    cell = CalibrationCell(loaded, episode=2)
    assert cell.n_agents == 3 and cell.agent_ids == ["r0", "r1", "r2"]
    assert cell.horizon == 4
    obs = cell.reset()
    assert obs.shape == (3, OBS_DIM) and obs.dtype == np.float32
    assert cell.episode == 2 and cell.iteration == 0
    assert cell.e_rms_mm.shape == (3,) and np.all(cell.e_rms_mm > 0)
    assert cell.privileged().shape == (3, PRIV_DIM)
    assert cell.state().shape == (state_dim(3),) == (cell.state_dim,)
    assert cell.state().dtype == np.float32


def test_batched_mdp_equals_one_agent_definition(loaded) -> None:
    cell = CalibrationCell(loaded)
    obs = cell.reset()
    rng = np.random.default_rng(0)
    ewma = np.full(3, np.nan)
    cfg = RewardConfig(**loaded.scenario.reward.model_dump())
    while not cell.done:
        x_before, out, e_prev = cell.x.copy(), cell.outcome, cell.e_prev_mm.copy()
        for a in range(3):
            q, pts = _concat(out.batches[a])
            ref, _, ewma[a] = agent_observation(
                cell.models[a], x_before[a], q, pts, ewma[a], cell.contexts[a]
            )
            np.testing.assert_allclose(obs[a], ref, rtol=1e-6, atol=1e-6)
        actions = rng.uniform(-1.5, 1.5, (3, P_MAX))
        k = cell.iteration
        obs, r, term, trunc, infos = cell.step(actions)
        for a in range(3):
            x_ref, excess = apply_action(
                x_before[a], actions[a], cell.models[a].mask, cell.models[a].trust
            )
            np.testing.assert_allclose(cell.x[a], x_ref, rtol=0, atol=1e-18)
            assert infos[a]["trust_excess"] == pytest.approx(excess)
            r_ref = reward(
                cfg,
                e_prev[a],
                cell.e_rms_mm[a],
                cell.trace_mm[a, 0],
                actions[a],
                cell.models[a].mask,
                excess,
                out.skipped_collision[a] / cell.sim.n_meas,
                k,
                cell.horizon,
            )
            assert r[a] == pytest.approx(r_ref, rel=1e-12, abs=1e-12)
        assert not term.any()
        assert trunc.all() == cell.done


def test_truncation_and_trust_region(loaded) -> None:
    cell = CalibrationCell(loaded)
    cell.reset()
    big = np.full((3, P_MAX), 4.0)
    _, _, _, _, infos = cell.step(big)
    # Clipped to the trust region on identifiable slots only, and the excess reported.
    for a, m in enumerate(cell.models):
        np.testing.assert_allclose(cell.x[a], np.where(m.mask, m.trust, 0.0))
        assert infos[a]["trust_excess"] == pytest.approx(3.0)
    for _ in range(cell.horizon - 1):
        obs, _, term, trunc, _ = cell.step(np.zeros((3, P_MAX)))
    assert trunc.all() and not term.any() and cell.done
    assert cell.trace_mm.shape == (3, cell.horizon + 1)
    assert obs.shape == (3, OBS_DIM) and np.isfinite(obs).all()
    with pytest.raises(RuntimeError):
        cell.step(np.zeros((3, P_MAX)))


def test_reset_reproducible_and_episodes_differ(loaded) -> None:
    cell = CalibrationCell(loaded, episode=4)
    first = cell.reset()
    np.testing.assert_array_equal(cell.reset(episode=4), first)
    assert cell.episode == 4
    nxt = cell.reset()
    assert cell.episode == 5
    assert not np.array_equal(nxt, first)


@pytest.mark.parametrize("kind", ["sparse", "time_weighted"])
def test_reward_variants(kind: str) -> None:
    loaded = grid_cell(1, iterations=3, validation=4, extra=f"reward: {{kind: {kind}}}\n")
    cell = CalibrationCell(loaded)
    cell.reset()
    rs = [cell.step(np.zeros((1, P_MAX)))[1][0] for _ in range(3)]
    if kind == "sparse":
        assert rs[0] == 0.0 and rs[1] == 0.0 and rs[2] != 0.0
    else:
        assert all(r < 0 for r in rs)
