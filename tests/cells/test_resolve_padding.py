"""The window re-solve skips its zero-weight rows (short batches' padding, batches beyond a
row's L) and its result is bitwise the one that evaluates every row."""

from __future__ import annotations

import copy

import numpy as np

from fleetcal.cells import elastic_kernels, steered_ekf
from fleetcal.cells.arm_stack import ArmStack
from fleetcal.cells.elastic_states import ElasticModel
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import load_robot
from fleetcal.policies import training

ARMS = [
    ArmGeometry.mounted(load_robot(m), (0.6 * i, 0.0, 0.0)) for i, m in enumerate(["ur5", "irb120"])
]


def _live(shape: tuple[int, int], seed: int = 3) -> np.ndarray:
    live = np.random.default_rng(seed).random(shape) < 0.5
    live[:, 0] = True
    return live


def test_live_jacobian_is_the_full_one_on_live_points_and_zero_elsewhere() -> None:
    rng = np.random.default_rng(1)
    x, q = rng.normal(0, 2e-3, (2, 39)), rng.uniform(-3, 3, (2, 9, 6))
    live = _live((2, 9))
    stack = ArmStack(ARMS)
    J, pts = stack.jacobian(x, q)
    Jl, pl = stack.jacobian(x, q, live=live)
    assert np.array_equal(Jl[live], J[live]) and np.array_equal(pl[live], pts[live])
    assert not Jl[~live].any() and not pl[~live].any()


def test_live_elastic_columns_and_weighted_pair_zero_the_dead_rows_only() -> None:
    rng = np.random.default_rng(2)
    J, tau = rng.normal(size=(2, 9, 3, 39)), rng.normal(size=(2, 9, 6))
    live = _live((2, 9))
    model = ElasticModel(ARMS)
    full, part = (
        model.with_columns(J, tau),
        model.with_columns(J * live[..., None, None], tau, live),
    )
    assert np.array_equal(part[live], full[live]) and not part[~live].any()
    scale, weight = rng.random((2, 51)), rng.random((2, 9)) * live
    Js, Jw = elastic_kernels.scaled_and_weighted(full, scale, weight)
    ref_s = full * scale[:, None, None, :]
    assert np.array_equal(Js[live], ref_s[live]) and not Js[~live].any()
    assert np.array_equal(Jw, ref_s * weight[:, :, None, None])


def test_resolve_is_bitwise_the_one_over_every_row(monkeypatch) -> None:
    cfg = copy.deepcopy(training.load_train_config(None))
    cfg["training"]["arms_per_cell"] = [1, 2]
    env = training.make_env(cfg, 0)
    cells, rng = env.cells, np.random.default_rng(0)
    for _ in range(12):
        cells.step(rng.normal(0.0, 0.3, (cells.R, env.num_actions)))
    ekf = cells.ekf
    L = np.minimum(np.full(ekf.batch, 40), ekf.window.count)
    assert ekf.window.problem(L, ekf.Q, ekf.P0)[2].min() == 0.0  # there is padding to skip
    fast = ekf._resolve(L)
    every = ekf._jacobian
    monkeypatch.setattr(ekf, "_jacobian", lambda x, q, tau=None, live=None: every(x, q, tau))

    def dense(J, scale, weight):
        Js = J * scale[:, None, None, :]
        return Js, Js * weight[:, :, None, None]

    monkeypatch.setattr(steered_ekf, "scaled_and_weighted", dense)
    assert np.array_equal(ekf._resolve(L), fast)
