"""Resuming a training run from rsl-rl's model_*.pt: the checks before any folder is made or
network built (a file that is no such checkpoint, one trained under other settings), the
settings each checkpoint carries, and what a run that failed before training takes back."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from fleetcal.cells.errors import ConfigError

RUN_SETTINGS = "fleetcal_run.json"  # beside a run's model_*.pt: what a resume must match


def run_settings(cfg: dict[str, Any]) -> dict[str, Any]:
    """The settings that shape the networks' inputs and outputs: a resume under other ones
    would load without an error and train on inputs the weights never saw."""
    tr = cfg["training"]
    return {
        "estimator": str(tr.get("estimator", "ekf")),
        "neighbours": bool(tr.get("neighbours", True)),
        "cell_critic": bool(tr.get("cell_critic", True)),
        "actor": str(cfg["runner"]["actor"].get("class_name", "")),
    }


def saved_run_settings(path: Path) -> dict[str, Any] | None:
    """The settings a model_*.pt was trained under: in the file itself (rsl-rl's `infos`),
    else in the RUN_SETTINGS beside it; None for files written before either."""
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception:  # unreadable: check_resume_file says why
        return None
    infos = data.get("infos") if isinstance(data, dict) else None
    if isinstance(infos, dict) and isinstance(infos.get(RUN_SETTINGS), dict):
        return infos[RUN_SETTINGS]
    beside = path.parent / RUN_SETTINGS
    if not beside.is_file():
        return None
    try:
        saved = json.loads(beside.read_text(encoding="utf-8"))
    except (OSError, ValueError):  # UnicodeDecodeError is a ValueError
        saved = None
    if not isinstance(saved, dict):
        raise ConfigError(beside, "--resume", "unreadable run settings beside the checkpoint")
    return saved


def save_settings_inside(runner: OnPolicyRunner, settings: dict[str, Any]) -> None:
    """Every model_*.pt the runner writes carries the run's settings, so a copy moved away
    from its folder is still checked on --resume."""
    raw_save = runner.save

    def save(path: str, infos: dict | None = None) -> None:
        raw_save(path, {**(infos or {}), RUN_SETTINGS: settings})

    runner.save = save  # type: ignore[method-assign]


def check_resume_settings(path: Path, cfg: dict[str, Any]) -> None:
    """Refuse a resume whose run had other settings (saved_run_settings); files written
    before the settings were kept are not checked."""
    saved = saved_run_settings(Path(path))
    if saved is None:
        return
    now = run_settings(cfg)
    differ = [f"{k} {saved.get(k)!r} -> {v!r}" for k, v in now.items() if saved.get(k) != v]
    if differ:
        flags = [_flag(k, saved.get(k)) for k in now if saved.get(k) != now[k]]
        why = f"its run was trained with other settings ({', '.join(differ)}); resume with theirs"
        if all(flags):
            why += f": add {' '.join(flags)}"
        raise ConfigError(path, "--resume", why)


def _flag(key: str, value: Any) -> str | None:
    """The `fleetcal train` option that gives a saved setting back (None: the config's)."""
    if key == "estimator":
        return f"--estimator {value}"
    if key == "actor":
        kind = "gru" if "RNN" in str(value) else "mlp" if "MLP" in str(value) else None
        return f"--actor {kind}" if kind else None
    if key == "neighbours" and value is False:
        return "--no-neighbours"
    if key == "cell_critic" and value is False:
        return "--per-arm-critic"
    return None


def unmake_run_folder(log_path: Path, made: bool) -> None:
    """Take back the folder a run that failed before training made, if nothing is in it."""
    if made and log_path.is_dir() and not any(log_path.iterdir()):
        log_path.rmdir()


def check_resume_file(path: Path) -> None:
    """Refuse a --resume file that is no rsl-rl model_*.pt (text, truncated, an exported
    policy) before any folder is made or network built: a ConfigError naming it."""
    if Path(path).is_dir():
        raise ConfigError(path, "--resume", "is a folder; expected a model_*.pt file")
    try:
        saved = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise ConfigError(path, "--resume", "file not found") from None
    except Exception as exc:  # any unreadable file is the same user error; the unpickler's
        # own words ("Memo value not found at index 101") say nothing to the user
        why = f"torch cannot read it: {type(exc).__name__}"
        raise ConfigError(path, "--resume", f"not a torch checkpoint ({why})") from None
    if not isinstance(saved, dict) or "actor_state_dict" not in saved:
        why = "not an rsl-rl model_*.pt (an exported policy cannot resume; use a model_*.pt"
        raise ConfigError(path, "--resume", why + " from the run's log dir)")


def resume_from(runner: OnPolicyRunner, path: Path) -> None:
    """Load an rsl-rl model_*.pt into the runner and keep the actor's normaliser frozen, as
    the run that wrote it had it (the freeze is not part of the saved state); a file that
    is no such checkpoint, or one of another network, is a ConfigError naming it."""
    check_resume_file(path)
    try:
        runner.load(str(path))
    except (RuntimeError, KeyError, ValueError) as exc:  # networks, missing parts, optimizer
        first = str(exc).splitlines()[0][:160].rstrip(":")
        why = f"does not match this config's networks (--actor, --estimator?): {first}"
        raise ConfigError(path, "--resume", why) from None
    runner.current_learning_iteration += 1
    norm = getattr(runner.alg.actor, "obs_normalizer", None)
    if norm is not None and hasattr(norm, "until"):
        norm.until = 0  # EmpiricalNormalization.update returns once count >= until
