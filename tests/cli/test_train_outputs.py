"""`fleetcal train` finds out before any training, and before it makes a folder, that it could
not keep its results or could not resume: one line naming the option, exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from fleetcal.policies.policy_checkpoint import shipped_checkpoint

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _train_fails(cwd: Path, *argv: str) -> str:
    proc = subprocess.run(
        [FLEETCAL, "train", "--iterations", "0", *argv],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=cwd,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out and "Actor Model" not in out, out  # no network built
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), out
    assert not (cwd / "runs").exists()  # no run folder (nor fleetcal_run.json) left behind
    return lines[0]


def test_an_out_path_under_a_file_or_nowhere(tmp_path):
    (tmp_path / "f.txt").write_text("x")
    assert _train_fails(tmp_path, "--out", "f.txt/p.pt") == (
        "error: --out: f.txt: is a file, not a folder"
    )
    line = _train_fails(tmp_path, "--out", "/proc/nowhere/p.pt")
    assert line.startswith("error: --out: /proc/nowhere: cannot create this folder")


def test_a_log_dir_that_is_a_file(tmp_path):
    (tmp_path / "logs").write_text("x")
    line = _train_fails(tmp_path, "--log-dir", "logs")
    assert line == "error: --log-dir: logs: is a file, not a folder"


def _truncated(path: Path) -> None:
    torch.save({"actor_state_dict": {"w": torch.zeros(4096)}}, path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda p: p.write_text("not a checkpoint\n"), "not a torch checkpoint"),
        (_truncated, "not a torch checkpoint"),
        (lambda p: p.write_bytes(shipped_checkpoint().read_bytes()), "an exported policy cannot"),
        (lambda p: p.mkdir(), "is a folder; expected a file"),
    ],
)
def test_a_resume_file_that_is_no_model_checkpoint(tmp_path, make, expected):
    make(tmp_path / "model.pt")
    logs = tmp_path / "logs"
    line = _train_fails(tmp_path, "--resume", "model.pt", "--log-dir", str(logs))
    assert line.startswith("error: --resume: model.pt: ") and expected in line
    assert not logs.exists()


def test_a_resume_under_other_settings_makes_no_folder(tmp_path):
    import json

    run = tmp_path / "run"
    run.mkdir()
    torch.save({"actor_state_dict": {"w": torch.zeros(4)}}, run / "model_3.pt")
    settings = {"estimator": "ekf", "neighbours": True, "cell_critic": True, "actor": ""}
    (run / "fleetcal_run.json").write_text(json.dumps(settings))
    logs = tmp_path / "logs"
    line = _train_fails(tmp_path, "--resume", "run/model_3.pt", "--log-dir", str(logs))
    assert ": its run was trained with other settings (estimator" in line
    assert not logs.exists()
    gru = "fleetcal.policies.steering_actor:SteeringRNNModel"
    settings = {"estimator": "ekf", "neighbours": True, "cell_critic": True, "actor": gru}
    (run / "fleetcal_run.json").write_text(json.dumps(settings))
    line = _train_fails(tmp_path, "--resume", "run/model_3.pt", "--log-dir", str(logs))
    assert line.endswith("resume with theirs: add --estimator ekf --actor gru"), line


def test_a_resume_of_another_network_takes_back_its_log_dir(tmp_path):
    """Found only once the networks are built (no settings to compare): refused in one line,
    and the --log-dir the command made goes with it."""
    torch.save({"actor_state_dict": {"w": torch.zeros(4)}, "iter": 3}, tmp_path / "model_3.pt")
    logs = tmp_path / "logs"
    proc = subprocess.run(
        [FLEETCAL, "train", "--iterations", "0", "--resume", "model_3.pt", "--log-dir", "logs"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "does not match this config's networks" in proc.stderr.strip().splitlines()[-1]
    assert not logs.exists()


def _quick_train(cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    """One PPO iteration without the warm start (about 15 s), which must succeed."""
    proc = subprocess.run(
        [FLEETCAL, "train", "--no-warm-start", "--iterations", "1", *argv],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    return proc


def test_no_warm_start_is_a_quick_first_run_and_lets_a_gru_train(tmp_path):
    proc = _quick_train(tmp_path, "--actor", "gru", "--log-dir", "logs")
    assert "imitation:" not in proc.stdout  # no paired rollouts
    assert (tmp_path / "logs" / "calibration_policy.pt").is_file()


def _export_fails(cwd: Path, *argv: str) -> str:
    proc = subprocess.run(
        [FLEETCAL, "export", *argv], capture_output=True, text=True, timeout=120, cwd=cwd
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_export_names_the_folder_it_cannot_make_and_a_folder_checkpoint(tmp_path):
    line = _export_fails(tmp_path, "--onnx", "/proc/nowhere/p.onnx")
    assert (
        line == "error: --onnx: cannot create its folder /proc/nowhere: No such file or directory"
    )
    (tmp_path / "f.txt").write_text("x")
    line = _export_fails(tmp_path, "--onnx", "f.txt/p.onnx")
    assert line == "error: --onnx: f.txt: is a file, not a folder"
    (tmp_path / "dir.pt").mkdir()
    line = _export_fails(tmp_path, "--checkpoint", "dir.pt", "--onnx", "p.onnx")
    assert line == "error: --checkpoint: dir.pt: is a folder; expected a checkpoint file"
    assert not (tmp_path / "p.onnx").exists()


def test_the_shipped_checkpoints_folder_is_refused_as_an_output(tmp_path):
    shipped = shipped_checkpoint()
    line = _train_fails(tmp_path, "--out", str(shipped))
    assert "--out" in line and "is in the package's shipped checkpoints" in line, line
    line = _train_fails(tmp_path, "--log-dir", str(shipped.parent / "mine"))
    assert "--log-dir" in line and "shipped checkpoints" in line, line
    assert not (shipped.parent / "mine").exists()


def test_replaced_outputs_are_named_before_the_training(tmp_path):
    (tmp_path / "mine.pt").write_bytes(b"an earlier policy")
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "model_0.pt").write_bytes(b"an earlier run")
    proc = _quick_train(tmp_path, "--log-dir", "logs", "--out", "mine.pt")
    assert "warning: mine.pt exists; this run replaces it when it ends" in proc.stderr
    assert "warning: logs holds an earlier training run (model_0.pt)" in proc.stderr
    assert (tmp_path / "mine.pt").read_bytes() != b"an earlier policy"
    closing = [ln for ln in proc.stdout.splitlines() if ln.startswith("trained in")]
    assert closing and "nan" not in closing[0], proc.stdout[-1000:]


def test_no_warm_start_without_ppo_iterations_is_refused(tmp_path):
    line = _train_fails(tmp_path, "--no-warm-start")  # --iterations 0, as the config's
    assert "field '--no-warm-start'" not in line and "--no-warm-start: trains nothing" in line


def test_an_interrupted_training_names_the_checkpoint_to_resume(tmp_path):
    from fleetcal.cli.train import _where_to_resume

    assert "no checkpoint in" in _where_to_resume(tmp_path)
    for name in ("model_0.pt", "model_10.pt", "model_9.pt"):
        (tmp_path / name).write_bytes(b"")
    said = _where_to_resume(tmp_path)
    assert "model_0.pt, model_9.pt, model_10.pt" in said
    assert f"--resume {tmp_path / 'model_10.pt'} --iterations N" in said
    (tmp_path / "model_good.pt").write_bytes(b"")
    assert f"--resume {tmp_path / 'model_good.pt'}" in _where_to_resume(tmp_path)


def test_the_resume_hint_repeats_the_runs_settings(tmp_path):
    from argparse import Namespace

    from fleetcal.cli.train import _settings_flags, _where_to_resume

    plain = dict(config=None, estimator=None, reward=None, actor="mlp")
    assert _settings_flags(Namespace(**plain, no_neighbours=False, per_arm_critic=False)) == ""
    given = Namespace(
        config=Path("my.yaml"), estimator="ekf", reward="sparse", actor="gru",
        no_neighbours=True, per_arm_critic=True,
    )  # fmt: skip
    flags = _settings_flags(given)
    assert flags == (
        " --config my.yaml --estimator ekf --reward sparse --actor gru --no-neighbours"
        " --per-arm-critic"
    )
    (tmp_path / "model_3.pt").write_bytes(b"")
    assert f"--iterations N{flags}` continues from model_3.pt" in _where_to_resume(tmp_path, flags)


def test_export_names_the_file_it_replaces(tmp_path):
    target = tmp_path / "p.onnx"
    target.write_bytes(b"old")
    proc = subprocess.run(
        [FLEETCAL, "export", "--onnx", str(target)], capture_output=True, text=True, timeout=180
    )
    assert proc.returncode == 0, proc.stderr
    assert f"warning: {target} exists; this export replaces it" in proc.stderr
    assert target.read_bytes() != b"old"
