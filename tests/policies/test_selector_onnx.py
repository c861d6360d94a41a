"""The exported bank selector runs in onnxruntime at batch 1 and 64 and picks as rl_bank does
(a GRU's state carried through the graph as the numpy selector carries it)."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
import torch

from fleetcal.cli.main import main
from fleetcal.policies.bank_selector import (
    Standardiser,
    load_selector,
    save_selector,
    shipped_selector,
)
from fleetcal.policies.memory_bank import FEATURE_DIM, N_MEMBERS
from fleetcal.policies.selector_nets import net_for
from fleetcal.policies.selector_onnx import INPUT, STATE, export_selector_onnx


@pytest.mark.parametrize("batch", [1, 64])
@pytest.mark.parametrize("memory", ["mlp", "gru"])
def test_exported_nets_of_both_memories_step_as_numpy(tmp_path, memory, batch):
    torch.manual_seed(1)
    rng = np.random.default_rng(batch)
    st = Standardiser(rng.normal(size=FEATURE_DIM).astype(np.float32), np.full(FEATURE_DIM, 2.0))
    ckpt = save_selector(net_for(memory, 16), st, tmp_path / "s.pt", {})
    sess = ort.InferenceSession(
        str(export_selector_onnx(ckpt, tmp_path / "s.onnx")), providers=["CPUExecutionProvider"]
    )
    deployed, _ = load_selector(ckpt)
    h = np.zeros((batch, 16), np.float32)
    for _ in range(3):  # three updates: the state goes round
        x = rng.standard_normal((batch, FEATURE_DIM)).astype(np.float32)
        feeds = {INPUT: x, STATE: h} if memory == "gru" else {INPUT: x}
        out = sess.run(None, feeds)
        np.testing.assert_allclose(out[0], deployed.step(x), atol=1e-5)
        if memory == "gru":
            h = out[1]
            np.testing.assert_allclose(h, deployed.h, atol=1e-5)


@pytest.mark.parametrize("batch", [1, 64])
def test_selector_onnx_matches_the_deployed_numpy_net(tmp_path, batch):
    path = export_selector_onnx(shipped_selector(), tmp_path / "s.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(batch).standard_normal((batch, FEATURE_DIM)).astype(np.float32)
    feeds = {INPUT: x}
    deployed, _ = load_selector(shipped_selector())
    if len(sess.get_inputs()) == 2:  # a GRU selector, from its episode's start
        feeds[STATE] = np.zeros((batch, sess.get_inputs()[1].shape[1]), np.float32)
    y = sess.run(None, feeds)[0]
    assert y.shape == (batch, N_MEMBERS)
    expected = deployed.step(x)
    np.testing.assert_allclose(y, expected, atol=1e-5)
    assert (y.argmax(1) == expected.argmax(1)).all()
    shape = sess.get_inputs()[0].shape
    assert isinstance(shape[0], str) and shape[1] == FEATURE_DIM


def test_export_bank_selector_command(tmp_path, capsys):
    assert main(["export", "--bank-selector", "--onnx", str(tmp_path / "s.onnx")]) == 0
    said = capsys.readouterr().out  # the interface read back, the GRU's state included
    assert "inputs 'features' [batch, " in said and "'state' [batch, " in said
    assert "outputs 'scores' [batch, " in said and "'next_state' [batch, " in said
    assert (tmp_path / "s.onnx").stat().st_size > 1000
    policy = tmp_path / "policy.onnx"
    from fleetcal.policies.policy_checkpoint import shipped_checkpoint

    args = ["export", "--bank-selector", "--checkpoint", str(shipped_checkpoint())]
    assert main([*args, "--onnx", str(policy)]) == 2
    err = capsys.readouterr().err
    assert "not a fleetcal bank selector" in err and not policy.exists()


def test_bench_policy_reports_the_selector(tmp_path, capsys):
    args = ["--reps", "20", "--updates", "8", "--cells", "1", "--env-steps", "2"]
    assert main(["bench", "policy", *args, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "selector onnxruntime_batch64" in out and "full update (rl_bank)" in out
    assert (tmp_path / "bank_selector.onnx").is_file()
