"""Build calibrators from their scenario entries; unknown options are errors."""

from __future__ import annotations

import inspect
from typing import Any

from fleetcal.cells.errors import ConfigError
from fleetcal.policies.base import Calibrator
from fleetcal.policies.elastic_kalman import (
    ElasticKalmanCalibrator,
    FadingMovingHorizonCalibrator,
    MovingHorizonElasticCalibrator,
)
from fleetcal.policies.elasto_geometric import ElastoGeometricCalibrator
from fleetcal.policies.iterative_jacobian import IterativeJacobianCalibrator
from fleetcal.policies.kalman import KalmanCalibrator
from fleetcal.policies.least_squares import LeastSquaresCalibrator
from fleetcal.policies.memory_bank import MemoryBankCalibrator
from fleetcal.policies.no_calibration import NoCalibration

KINDS: dict[str, type[Calibrator]] = {
    "lm": LeastSquaresCalibrator,
    "lm_elastic": ElastoGeometricCalibrator,
    "iterative_jacobian": IterativeJacobianCalibrator,
    "ekf": KalmanCalibrator,
    "ekf_elastic": ElasticKalmanCalibrator,
    "mhe_elastic": MovingHorizonElasticCalibrator,
    "mhe_fading": FadingMovingHorizonCalibrator,
    "mhe_bank": MemoryBankCalibrator,
    "none": NoCalibration,
}


def option_names(kind: str) -> list[str]:
    """The options a kind takes: its constructor's named parameters (a catch-all *args or
    **kwargs, as `none` inherits, names no option)."""
    cls = _class_for(kind)
    params = inspect.signature(cls.__init__).parameters.values()
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in params if p.name != "self" and p.kind in named]


def _class_for(kind: str) -> type[Calibrator]:
    if kind == "rl":
        from fleetcal.policies.rl_calibrator import RLCalibrator

        return RLCalibrator
    if kind == "rl_bank":
        from fleetcal.policies.bank_selector import BankSelectorCalibrator

        return BankSelectorCalibrator
    if kind not in KINDS:
        known = sorted([*KINDS, "rl", "rl_bank"])
        raise ValueError(f"unknown calibrator kind {kind!r}; known: {known}")
    return KINDS[kind]


def make_calibrator(kind: str, options: dict[str, Any], name: str | None = None) -> Calibrator:
    """Instantiate; raises ValueError naming an unknown option and listing the valid ones."""
    cls = _class_for(kind)
    valid = option_names(kind)
    unknown = [k for k in options if k not in valid]
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for calibrator kind {kind!r}; valid: {valid}"
        )
    try:
        cal = cls(**options)
    except ConfigError as exc:  # from the options model: say which calibrator entry it was
        where = f"calibrators[{name or kind}]"
        raise ConfigError(exc.file, f"{where}.{exc.field}", exc.message, exc.line) from None
    if name:
        cal.name = name
    return cal
