"""Where a training command may write: never over the package's shipped files."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.option_values import warn_replaced

__all__ = ["not_shipped", "shipped_folder", "warn_replaced"]


def shipped_folder() -> Path:
    """The package's checkpoints folder (the shipped policy, selector and model cards)."""
    return Path(str(importlib.resources.files("fleetcal.policies.checkpoints")))


def not_shipped(path: Path | None, option: str) -> Path | None:
    """path, unless it lies in the shipped checkpoints folder: every later `rl` or `rl_bank`
    row would silently run the new file in place of the released one."""
    if path is None:
        return None
    folder = shipped_folder().resolve()
    where = Path(path).resolve()
    if where == folder or folder in where.parents:
        raise ConfigError(
            path, option, "is in the package's shipped checkpoints; write your own file elsewhere"
        )
    return path
