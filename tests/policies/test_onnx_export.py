"""The exported ONNX actor runs in onnxruntime at batch 1 and 64 and equals the torch actor."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
import torch

from fleetcal.cells.steered_mdp import OBS_DIM, WINDOW_ACTION_DIM
from fleetcal.cli.main import main
from fleetcal.policies.onnx_export import export_onnx
from fleetcal.policies.policy_checkpoint import load_actor, shipped_checkpoint


@pytest.mark.parametrize("batch", [1, 64])
def test_onnx_runs_at_any_batch_and_matches_torch(tmp_path, batch):
    path = export_onnx(shipped_checkpoint(), tmp_path / "p.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(batch).standard_normal((batch, OBS_DIM)).astype(np.float32)
    (y,) = sess.run(None, {"obs": x})
    assert y.shape == (batch, WINDOW_ACTION_DIM)  # the shipped policy steers mhe_elastic
    policy, _ = load_actor(shipped_checkpoint())
    with torch.inference_mode():
        np.testing.assert_allclose(y, policy(torch.from_numpy(x)).numpy(), atol=1e-5)
    shape = sess.get_inputs()[0].shape
    assert isinstance(shape[0], str) and shape[1] == OBS_DIM


def test_export_command(tmp_path, capsys):
    assert main(["export", "--onnx", str(tmp_path / "x.onnx")]) == 0
    assert (tmp_path / "x.onnx").stat().st_size > 1000
    assert main(["export", "--checkpoint", str(tmp_path / "no.pt"), "--onnx", "y.onnx"]) == 2
    err = capsys.readouterr().err
    assert "no.pt" in err and "--checkpoint" in err and "file not found" in err
