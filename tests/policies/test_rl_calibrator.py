"""RLCalibrator: loads the shipped checkpoint, sees what the env sees, calibrates, fast enough."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import GN_DAMPING, OBS_DIM, P_MAX
from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.gain_actor import GainMLPModel
from fleetcal.policies.policy_checkpoint import (
    NumpyActor,
    load_actor,
    save_actor,
    shipped_checkpoint,
)
from fleetcal.policies.registry import make_calibrator

SHORT = """
name: rl_short_{robot}
seed: 11
iterations: 12
cell:
  robots:
    - {{id: r0, model: {robot}}}
  tracker: {{outlier_rate: 0.0}}  # a GN-step method follows any outlier; not what is tested
poses: {{program: grid, per_iteration: 8, count: 32}}
validation: {{count: 10, iso_cycles: 2}}
"""


def short(robot: str):
    return scenario_from_text(SHORT.format(robot=robot))


def untrained_gain_policy(path, base_gain: float = 0.5):
    """A GainMLPModel straight from its constructor: exactly the gain-0.5 GN update."""
    obs = TensorDict({"policy": torch.zeros(2, OBS_DIM)}, batch_size=[2])
    actor = GainMLPModel(
        obs, {"actor": ["policy"]}, "actor", P_MAX, hidden_dims=[16], base_gain=base_gain
    )
    meta = {"hidden_dims": [16], "activation": "elu", "horizon": 12}
    return save_actor(actor, path, meta)


def test_shipped_checkpoint_loads_with_its_metadata():
    path = shipped_checkpoint()
    assert path.is_file() and path.stat().st_size < 2 * 1024 * 1024
    policy, meta = load_actor(path)
    assert meta["git_commit"] and meta["scenario"]
    assert set(meta["robots"]) >= {"ur5", "irb120"}
    out = policy(torch.zeros(1, OBS_DIM))
    assert out.shape == (1, P_MAX)


def test_missing_checkpoint_names_the_path(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(FileNotFoundError, match=r"nope\.pt"):
        make_calibrator("rl", {"checkpoint": str(missing)})


@pytest.mark.parametrize("robot", ["ur5", "irb120"])
def test_shipped_policy_reduces_the_error(robot):
    res = run_episode(short(robot), CalibratorEntry(name="rl", kind="rl"), 0)
    trace = res.trace_mm[0]
    assert trace[-1] < 0.3 * trace[0], trace
    assert trace[-1] < 1.0


def test_observation_and_update_match_the_env(tmp_path):
    """Driven by the same actor, the cell (training view) and RLCalibrator through
    `fleetcal run`'s loop (deployment view) give the same E_rms trace."""
    path = shipped_checkpoint()
    loaded = short("ur5")
    res = run_episode(
        loaded, CalibratorEntry(name="rl", kind="rl", options={"checkpoint": str(path)}), 2
    )
    policy, _ = load_actor(path)
    cell = CalibrationCell(loaded, episode=2)
    obs = cell.reset()
    while cell.iteration < cell.horizon:
        with torch.inference_mode():
            a = policy(torch.from_numpy(obs)).numpy()
        obs, *_ = cell.step(a)
    np.testing.assert_allclose(cell.trace_mm, res.trace_mm, rtol=1e-6, atol=1e-9)


def test_untrained_gain_policy_is_the_iterative_jacobian_update(tmp_path):
    path = untrained_gain_policy(tmp_path / "g.pt")
    loaded = short("irb120")
    rl = run_episode(
        loaded, CalibratorEntry(name="rl", kind="rl", options={"checkpoint": str(path)}), 1
    )
    # The observation's GN step uses calibration_mdp.GN_DAMPING; compare like with like.
    opts = {"gain": 0.5, "damping": GN_DAMPING}
    ij = run_episode(loaded, CalibratorEntry(name="ij", kind="iterative_jacobian", options=opts), 1)
    np.testing.assert_allclose(rl.trace_mm, ij.trace_mm, atol=1e-6)


def test_update_is_far_inside_a_10_ms_control_cycle():
    res = run_episode(short("ur5"), CalibratorEntry(name="rl", kind="rl"), 0)
    assert np.median(res.update_ms) < 10.0


@pytest.mark.parametrize("gain", [True, False])
def test_numpy_actor_equals_the_torch_actor(tmp_path, gain):
    torch.manual_seed(0)
    obs = TensorDict({"policy": torch.randn(64, OBS_DIM)}, batch_size=[64])
    cls = GainMLPModel if gain else MLPModel
    kw = {"base_gain": 0.4} if gain else {}
    actor = cls(
        obs,
        {"actor": ["policy"]},
        "actor",
        P_MAX,
        hidden_dims=[32, 16],
        obs_normalization=True,
        **kw,
    )
    actor.train()
    actor.update_normalization(obs)
    for p in actor.mlp.parameters():
        torch.nn.init.normal_(p, std=0.3)
    path = save_actor(actor, tmp_path / "a.pt", {"hidden_dims": [32, 16], "activation": "elu"})
    policy, meta = load_actor(path)
    with torch.no_grad():
        expected = actor(obs).numpy()
        assert np.allclose(policy(obs["policy"]).numpy(), expected, atol=1e-5)
    got = NumpyActor(policy, meta["activation"])(obs["policy"].numpy())
    np.testing.assert_allclose(got, expected, atol=1e-5)
