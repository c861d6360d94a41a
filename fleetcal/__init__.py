"""fleetcal: simulator for fleets of self-calibrating industrial robot arms.

``fleetcal.run(...)``, ``fleetcal.load_scenario(...)`` and ``fleetcal.Results`` (see
fleetcal/api.py) are imported on first use, so ``import fleetcal.cells`` stays as light as
its layer: nothing above it is loaded.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["Results", "__version__", "load_scenario", "run"]

if TYPE_CHECKING:
    from fleetcal.api import Results, load_scenario, run


def __getattr__(name: str) -> Any:
    if name in ("run", "load_scenario", "Results"):
        from fleetcal import api

        return getattr(api, name)
    raise AttributeError(f"module 'fleetcal' has no attribute {name!r}")
