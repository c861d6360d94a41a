"""The exported bank selector runs in onnxruntime at batch 1 and 64 and picks as rl_bank does."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest

from fleetcal.cli.main import main
from fleetcal.policies.bank_selector import load_selector, shipped_selector
from fleetcal.policies.memory_bank import FEATURE_DIM, N_MEMBERS
from fleetcal.policies.selector_onnx import INPUT, export_selector_onnx


@pytest.mark.parametrize("batch", [1, 64])
def test_selector_onnx_matches_the_deployed_numpy_net(tmp_path, batch):
    path = export_selector_onnx(shipped_selector(), tmp_path / "s.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(batch).standard_normal((batch, FEATURE_DIM)).astype(np.float32)
    (y,) = sess.run(None, {INPUT: x})
    assert y.shape == (batch, N_MEMBERS)
    deployed, _ = load_selector(shipped_selector())
    np.testing.assert_allclose(y, deployed.scores(x), atol=1e-5)
    assert (y.argmax(1) == deployed.scores(x).argmax(1)).all()
    shape = sess.get_inputs()[0].shape
    assert isinstance(shape[0], str) and shape[1] == FEATURE_DIM


def test_export_bank_selector_command(tmp_path, capsys):
    assert main(["export", "--bank-selector", "--onnx", str(tmp_path / "s.onnx")]) == 0
    assert "input 'features'" in capsys.readouterr().out
    assert (tmp_path / "s.onnx").stat().st_size > 1000
    policy = tmp_path / "policy.onnx"
    from fleetcal.policies.policy_checkpoint import shipped_checkpoint

    args = ["export", "--bank-selector", "--checkpoint", str(shipped_checkpoint())]
    assert main([*args, "--onnx", str(policy)]) == 2
    out = capsys.readouterr().out
    assert "not a fleetcal bank selector" in out and not policy.exists()


def test_bench_policy_reports_the_selector(tmp_path, capsys):
    args = ["--reps", "20", "--updates", "8", "--cells", "1", "--env-steps", "2"]
    assert main(["bench", "policy", *args, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "selector onnxruntime_batch64" in out and "full update (rl_bank)" in out
    assert (tmp_path / "bank_selector.onnx").is_file()
