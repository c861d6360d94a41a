"""The recurrent (GRU) actor: the shipped form, torch and numpy, equals rsl-rl's trained
RNNModel step by step, and the deployed calibrator carries its hidden state like the env."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.cells.steered_cell import SteeredCells
from fleetcal.cells.steered_mdp import ACTION_DIM, OBS_DIM
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.policy_checkpoint import NumpyActor, load_actor, save_actor
from fleetcal.policies.regimes import FixedWorld
from fleetcal.policies.steering_actor import SteeringRNNModel

SHORT = """
name: rl_gru_short
seed: 11
iterations: 12
cell:
  robots:
    - {id: a, model: ur5, base: {position_m: [0.0, -1.0, 0.0]}}
    - {id: b, model: irb120, base: {position_m: [0.0, 1.0, 0.0]}}
poses: {program: grid, per_iteration: 5, count: 32}
validation: {count: 8, iso_cycles: 2}
disturbances:
  - {type: joint_fault, start: 6, joint: 2, offset_deg: 0.1, robots: [a]}
"""


def gru_actor(seed: int = 0) -> SteeringRNNModel:
    torch.manual_seed(seed)
    obs = TensorDict({"policy": torch.randn(64, OBS_DIM)}, batch_size=[64])
    model = SteeringRNNModel(
        obs,
        {"actor": ["policy"]},
        "actor",
        ACTION_DIM,
        hidden_dims=[16],
        obs_normalization=True,
        rnn_type="gru",
        rnn_hidden_dim=12,
        rnn_num_layers=1,
    )
    model.train()
    model.update_normalization(obs)
    for p in model.mlp.parameters():
        torch.nn.init.normal_(p, std=0.3)
    model.eval()
    return model


def saved(tmp_path, estimator: str = "ekf_elastic") -> str:
    meta = {"hidden_dims": [16], "activation": "elu", "estimator": estimator}
    return str(save_actor(gru_actor(), tmp_path / "gru.pt", meta))


def test_shipped_form_equals_the_trained_rnn_step_by_step(tmp_path):
    model = gru_actor()
    policy, _ = load_actor(saved(tmp_path))
    numpy_actor = NumpyActor(policy, "elu")
    assert policy.recurrent and numpy_actor.recurrent
    rng = np.random.default_rng(0)
    h_t, h_np = policy.initial_state(5), numpy_actor.initial_state(5)
    model.reset()
    for _ in range(6):
        obs = torch.from_numpy(rng.standard_normal((5, OBS_DIM)).astype(np.float32))
        with torch.inference_mode():
            ref = model(TensorDict({"policy": obs}, batch_size=[5]))
            ours, h_t = policy(obs, h_t)
        a_np, h_np = numpy_actor.step(obs.numpy(), h_np)
        np.testing.assert_allclose(ours.numpy(), ref.numpy(), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(a_np, ref.numpy(), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(h_np, h_t.numpy(), rtol=1e-4, atol=1e-5)


def test_deployed_recurrent_calibrator_sees_what_the_env_sees(tmp_path):
    """The same GRU driving the training env and `fleetcal run`'s loop reaches the same final
    error: the calibrator's hidden state starts at zero and steps once per update."""
    path = saved(tmp_path)
    loaded = scenario_from_text(SHORT)
    res = run_episode(
        loaded, CalibratorEntry(name="rl", kind="rl", options={"checkpoint": path}), 3
    )
    policy, _ = load_actor(path)
    cells = SteeredCells(FixedWorld(loaded), [2], episode_offset=3, elastic=True)
    h = policy.initial_state(2)
    for _ in range(loaded.scenario.iterations):
        with torch.inference_mode():
            a, h = policy(torch.from_numpy(cells.obs), h)
        cells.step(a.numpy())
    np.testing.assert_allclose(cells.last_e_new, res.trace_mm[:, -1], rtol=1e-5)


def test_recurrent_onnx_runs_at_any_batch_and_matches_torch(tmp_path):
    import onnxruntime as ort

    from fleetcal.policies.onnx_export import export_onnx

    path = saved(tmp_path)
    onnx_path = export_onnx(path, tmp_path / "gru.onnx")
    policy, _ = load_actor(path)
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    for batch in (1, 64):
        x = np.random.default_rng(batch).standard_normal((batch, OBS_DIM)).astype(np.float32)
        h = policy.initial_state(batch)
        for _ in range(3):
            with torch.inference_mode():
                ref, h_ref = policy(torch.from_numpy(x), h)
            a, h_out = sess.run(None, {"obs": x, "h_in": h.numpy()})
            np.testing.assert_allclose(a, ref.numpy(), rtol=1e-4, atol=1e-5)
            np.testing.assert_allclose(h_out, h_ref.numpy(), rtol=1e-4, atol=1e-5)
            h = h_ref


def test_bench_policy_times_a_recurrent_policys_decisions(tmp_path):
    """bench policy feeds a GRU's state to both runtimes (it had fed the ONNX graph `obs`
    alone, which a recurrent graph refuses)."""
    from fleetcal.bench.policy import decision_latency
    from fleetcal.policies.onnx_export import export_onnx

    path = saved(tmp_path)
    out = decision_latency(path, export_onnx(path, tmp_path / "gru.onnx"), reps=3)
    assert set(out) == {f"{rt}_batch{b}" for rt in ("torch", "onnxruntime") for b in (1, 64)}
