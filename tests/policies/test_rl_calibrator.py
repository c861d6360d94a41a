"""RLCalibrator: the shipped checkpoint loads and calibrates; at zero action it is the default
filter it steers; the deployed view equals the training env's; the numpy actor equals the
torch one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_ekf import ESTIMATORS
from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM, WINDOW_ACTION_DIM
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.policy_checkpoint import (
    NumpyActor,
    load_actor,
    save_actor,
    shipped_checkpoint,
)
from fleetcal.policies.regimes import FixedWorld
from fleetcal.policies.registry import make_calibrator
from fleetcal.policies.steering_actor import SteeringMLPModel

SHORT = """
name: rl_short_{robot}
seed: 11
iterations: 14
cell:
  robots:
    - {{id: r0, model: {robot}}}
poses: {{program: grid, per_iteration: 6, count: 32}}
validation: {{count: 10, iso_cycles: 2}}
disturbances:
  - {{type: joint_fault, start: 7, joint: 2, offset_deg: 0.1, robots: [r0]}}
"""


def short(robot: str):
    return scenario_from_text(SHORT.format(robot=robot))


def actor(zero: bool = True, seed: int = 0, actions: int = ACTION_DIM) -> SteeringMLPModel:
    torch.manual_seed(seed)
    obs = TensorDict({"policy": torch.randn(64, OBS_DIM)}, batch_size=[64])
    model = SteeringMLPModel(
        obs,
        {"actor": ["policy"]},
        "actor",
        actions,
        hidden_dims=[32, 16],
        obs_normalization=True,
    )
    model.train()
    model.update_normalization(obs)
    if not zero:
        for p in model.mlp.parameters():
            torch.nn.init.normal_(p, std=0.3)
    return model


def saved(tmp_path, zero: bool = True, estimator: str = "ekf") -> str:
    meta = {"hidden_dims": [32, 16], "activation": "elu", "estimator": estimator}
    name = f"{'zero' if zero else 'rand'}_{estimator}.pt"
    actions = WINDOW_ACTION_DIM if ESTIMATORS[estimator][0].window else ACTION_DIM
    return str(save_actor(actor(zero, actions=actions), tmp_path / name, meta))


def rl_entry(path: str) -> CalibratorEntry:
    return CalibratorEntry(name="rl", kind="rl", options={"checkpoint": path})


def test_shipped_checkpoint_loads_with_its_metadata():
    path = shipped_checkpoint()
    assert path.is_file() and path.stat().st_size < 2 * 1024 * 1024
    policy, meta = load_actor(path)
    assert meta["git_commit"] and meta["arms_per_cell"]
    assert meta["estimator"] == "mhe_fading" and meta["imitation"]["samples"] > 0
    assert policy(torch.zeros(1, OBS_DIM)).shape == (1, WINDOW_ACTION_DIM)


def test_the_shipped_config_names_the_shipped_run():
    """`fleetcal train` with no flags reproduces the shipped weights (model card): the config's
    seed, iteration count, estimator and warm start are the shipped file's."""
    from fleetcal.policies.training import load_train_config

    _, meta = load_actor(shipped_checkpoint())
    tr = load_train_config()["training"]
    assert (tr["seed"], tr["iterations"], tr["estimator"], tr["imitation"]) == (
        meta["seed"],
        meta["ppo_iterations"],
        meta["estimator"],
        meta["config"]["training"]["imitation"],
    )


def test_missing_checkpoint_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.pt"):
        make_calibrator("rl", {"checkpoint": str(tmp_path / "nope.pt")})


@pytest.mark.parametrize("estimator", ["ekf", "ekf_elastic", "mhe_elastic", "mhe_fading"])
@pytest.mark.parametrize("robot", ["ur5", "irb120"])
def test_zero_action_policy_is_the_default_filter(tmp_path, robot, estimator):
    """A policy whose output is zero turns the calibrator into the default filter it steers
    (the EKF, the elasto-geometric EKF, that with its re-solve window, or that with a fading
    memory too), update by update, fault included."""
    loaded = short(robot)
    rl = run_episode(loaded, rl_entry(saved(tmp_path, estimator=estimator)), 1)
    ekf = run_episode(loaded, CalibratorEntry(name=estimator, kind=estimator), 1)
    np.testing.assert_allclose(rl.final_x, ekf.final_x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rl.trace_mm, ekf.trace_mm, rtol=0, atol=1e-9)


@pytest.mark.parametrize("robot", ["ur5", "irb120"])
def test_shipped_policy_calibrates(robot):
    res = run_episode(short(robot), CalibratorEntry(name="rl", kind="rl"), 0)
    trace = res.trace_mm[0]
    assert trace[-1] < 0.3 * trace[0], trace
    assert np.all(np.isfinite(trace))


TWO_ARMS = """
name: rl_two_arms
seed: 12
iterations: 10
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.0, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.0, 0.0]}}
poses: {program: grid, per_iteration: 5, count: 32}
validation: {count: 8, iso_cycles: 2}
disturbances:
  - {type: burst, start: 4, duration: 2, noise_factor: 6.0, outlier_rate: 0.2}
"""


@pytest.mark.parametrize("estimator", ["ekf", "ekf_elastic", "mhe_elastic", "mhe_fading"])
@pytest.mark.parametrize("text", [SHORT.format(robot="ur5"), TWO_ARMS], ids=["one", "two"])
def test_deployed_calibrator_sees_what_the_env_sees(tmp_path, text, estimator):
    """Driven by the same (non-zero) actor, the training env (neighbour features on) and
    RLCalibrator through `fleetcal run`'s loop reach the same estimates and final error."""
    path = saved(tmp_path, zero=False, estimator=estimator)
    loaded = scenario_from_text(text)
    res = run_episode(loaded, rl_entry(path), 3)
    policy, _ = load_actor(path)
    tuning, elastic = ESTIMATORS[estimator]
    cells = SteeredCells(
        FixedWorld(loaded), [len(loaded.arms)], episode_offset=3, tuning=tuning, elastic=elastic
    )
    for _ in range(loaded.scenario.iterations):
        with torch.inference_mode():
            a = policy(torch.from_numpy(cells.obs)).numpy()
        x_last = cells.ekf.x.copy()
        cells.step(a)
    # The last step reset the cell; its final estimate is what the update before produced.
    # float32 observations: last-bit differences reach the final error at ~1e-6 relative,
    # 1.05e-5 measured for two arms under mhe_elastic on an AMD EPYC host; a wrong feature
    # or update moves it by far more than 1e-4.
    np.testing.assert_allclose(cells.last_e_new, res.trace_mm[:, -1], rtol=1e-4)
    assert np.any(x_last != 0)


def test_every_update_is_timed():
    """Latency targets live in `fleetcal bench policy`; here only that each update is timed."""
    res = run_episode(short("ur5"), CalibratorEntry(name="rl", kind="rl"), 0)
    assert np.all(np.isfinite(res.update_ms)) and np.all(res.update_ms > 0)


def test_numpy_actor_equals_the_torch_actor(tmp_path):
    model = actor(zero=False)
    obs = torch.randn(64, OBS_DIM)
    path = save_actor(model, tmp_path / "a.pt", {"hidden_dims": [32, 16], "activation": "elu"})
    policy, meta = load_actor(path)
    with torch.no_grad():
        expected = model(TensorDict({"policy": obs}, batch_size=[64])).numpy()
        assert np.allclose(policy(obs).numpy(), expected, atol=1e-5)
    got = NumpyActor(policy, meta["activation"])(obs.numpy())
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_a_constant_forget_is_the_fading_classic(tmp_path):
    """mhe_elastic with `forget` f is the shipped design's filter steered by a policy that
    always answers "forget f" (and is neutral otherwise): the one-tuning classic a learned
    steering has to beat. f = 0.25 is a = 0.5, exact in float32."""
    model = actor(zero=True, actions=WINDOW_ACTION_DIM)
    last = [m for m in model.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        last.bias[3] = 0.5
    meta = {"hidden_dims": [32, 16], "activation": "elu", "estimator": "mhe_elastic"}
    path = str(save_actor(model, tmp_path / "forget.pt", meta))
    loaded = short("ur5")
    rl = run_episode(loaded, rl_entry(path), 2)
    fading = run_episode(
        loaded, CalibratorEntry(name="f", kind="mhe_elastic", options={"forget": 0.25}), 2
    )
    plain = run_episode(loaded, CalibratorEntry(name="m", kind="mhe_elastic"), 2)
    np.testing.assert_allclose(rl.trace_mm, fading.trace_mm, rtol=0, atol=1e-9)
    assert not np.allclose(fading.trace_mm, plain.trace_mm)
