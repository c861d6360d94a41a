"""Why a policy or selector file cannot be used, in one line, before any episode runs.

The loaders raise FileNotFoundError, their own one-line ValueErrors, or torch's unpickling
errors, which run to many lines; a user who points a scenario or a command at the wrong file
should read one sentence naming it.
"""

from __future__ import annotations

from pathlib import Path


def unusable_reason(kind: str, path: str | Path) -> str | None:
    """None when `path` loads as a file of calibrator `kind` ("rl" or "rl_bank"), otherwise
    why not (one line, without the path)."""
    from fleetcal.policies.bank_selector import load_selector
    from fleetcal.policies.policy_checkpoint import load_actor

    path = Path(path)
    command = "fleetcal train-bank" if kind == "rl_bank" else "fleetcal train"
    if path.is_dir():
        return f"{path} is a folder; expected a checkpoint file (written by `{command}`)"
    if not path.is_file():
        return f"file not found: {path} (write one with `{command}`)"
    what = "bank selector" if kind == "rl_bank" else "policy checkpoint"
    try:
        (load_selector if kind == "rl_bank" else load_actor)(path)
    except ValueError as exc:  # the loaders' own one-line reasons
        return f"not a usable {what}: {str(exc).removeprefix(f'{path}: ')}"
    except Exception as exc:  # torch's unpickling errors run to many lines
        return f"not a usable {what}: torch cannot read it ({type(exc).__name__})"
    return None


__all__ = ["unusable_reason"]
