"""Typed option models of every calibrator kind: the scenario's ``calibrators.N.options``.

Options come from user files, so each kind has a pydantic model with unknown keys forbidden,
exact types (an integer option refuses 1.5: ``max_nfev: 1.5`` once made scipy loop for minutes)
and finite, physically sensible bounds. Constructors call :func:`check_options`, so a bad value
is a :class:`ConfigError` naming the option (the CLI prints it and exits 2), never a
``TypeError`` deep inside scipy.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from fleetcal.cells.errors import ConfigError, echo
from fleetcal.cells.steered_ekf import FADING_FORGET


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


Window = Annotated[int, Field(ge=1, le=100_000)] | None
Nfev = Annotated[int, Field(ge=1, le=10_000)]


class LMOptions(_Options):
    """``lm``: Levenberg-Marquardt / TRF over the measurement history."""

    window: Window = None
    robust: bool = True
    robust_scale_um: Annotated[float, Field(gt=0, le=1e5)] = 60.0
    prior_weight: Annotated[float, Field(ge=0, le=1e6)] = 1.0
    max_nfev: Nfev = 30
    weighting: Literal["tracker", "isotropic"] = "tracker"
    scatter_um: Annotated[float, Field(ge=0, le=1e4)] | None = None


class ElasticLMOptions(_Options):
    """``lm_elastic``: LM with joint compliance and backlash parameters."""

    window: Window = None
    robust: bool = True
    robust_scale_um: Annotated[float, Field(gt=0, le=1e5)] = 60.0
    compliance_prior: Annotated[float, Field(gt=0, le=1.0)] = 1e-4
    backlash_prior_arcmin: Annotated[float, Field(gt=0, le=600.0)] = 2.0
    max_nfev: Nfev = 30


class IterativeJacobianOptions(_Options):
    """``iterative_jacobian``: damped Gauss-Newton steps."""

    gain: Annotated[float, Field(gt=0, le=2.0)] = 0.35
    damping: Annotated[float, Field(ge=0, le=1e9)] = 100.0


class EKFOptions(_Options):
    """``ekf``: extended Kalman filter with random-walk drift."""

    model_sigma_um: Annotated[float, Field(ge=0, le=1e5)] = 40.0
    drift_length_um_per_sqrt_h: Annotated[float, Field(ge=0, le=1e5)] = 10.0
    drift_angle_deg_per_sqrt_h: Annotated[float, Field(ge=0, le=10.0)] = 0.003
    period_s: Annotated[float, Field(gt=0, le=1e7)] = 60.0
    gate: Annotated[float, Field(gt=0, le=1e6)] = 16.27
    iterations: Annotated[int, Field(ge=1, le=100)] = 2


class ElasticEKFOptions(EKFOptions):
    """``ekf_elastic``: the EKF with joint compliance and backlash states."""

    model_sigma_um: Annotated[float, Field(ge=0, le=1e5)] = 15.0
    compliance_prior: Annotated[float, Field(gt=0, le=1.0)] = 1e-4
    backlash_prior_arcmin: Annotated[float, Field(gt=0, le=600.0)] = 2.0
    backlash_drift_arcmin_per_sqrt_h: Annotated[float, Field(ge=0, le=600.0)] = 0.3
    window: Annotated[int, Field(ge=0, le=200)] = 0
    forget: Annotated[float, Field(ge=0, lt=1)] = 0.0
    thermal: bool = False  # policies/thermal_compensation.py
    robust_prior: bool = False  # the window re-solve's prior under the soft-L1 loss (mhe only)

    @model_validator(mode="after")
    def _prior_of_a_window(self) -> ElasticEKFOptions:
        """robust_prior changes the window re-solve; without a window it would do nothing."""
        if self.robust_prior and self.window == 0:
            raise ValueError(
                "robust_prior: weighs the window re-solve's prior, and this filter has no "
                "window: add one (window: 40) or leave robust_prior out"
            )
        return self


class MovingHorizonElasticOptions(ElasticEKFOptions):
    """``mhe_elastic``: ekf_elastic with a re-solve window of the last batches."""

    window: Annotated[int, Field(ge=1, le=200)] = 40


class FadingMovingHorizonOptions(MovingHorizonElasticOptions):
    """``mhe_fading``: mhe_elastic with a fading memory."""

    forget: Annotated[float, Field(ge=0, lt=1)] = FADING_FORGET


class MemoryBankOptions(_Options):
    """``mhe_bank``: its members and rule are policies/memory_bank.py's; ``fault_shield``
    adds the offset refit and reports it through a step fault (policies/offset_refit.py)."""

    fault_shield: bool = False
    thermal: bool = False
    robust_prior: bool = False  # the members' re-solve prior under the soft-L1 loss


class RLBankOptions(_Options):
    """``rl_bank``: the learned bank selector; ``checkpoint`` is a path (default: shipped);
    ``fault_shield`` reports the offset refit through a step fault whatever the selector
    picks (policies/offset_refit.py); ``mixture`` > 0 reports the members' mixture under the
    selector's softmax at that temperature instead of its top member."""

    checkpoint: Annotated[str, Field(min_length=1, max_length=4096)] | None = None
    fault_shield: bool = True
    thermal: bool | None = None  # None: as the selector file was trained
    robust_prior: bool | None = None  # None: as the selector file was trained
    # the softmax temperature of the reported blend, 0: the top member; None: the default
    mixture: Annotated[float, Field(ge=0.0, le=100.0)] | None = None
    # members whose predictions of the batch part from the top member's by more are left out
    # of the blend; None: the default
    mixture_radius_mm: Annotated[float, Field(gt=0.0, le=1000.0)] | None = None


class RLOptions(_Options):
    """``rl``: the learned calibrator; ``checkpoint`` is a path (default: the shipped one)."""

    checkpoint: Annotated[str, Field(min_length=1, max_length=4096)] | None = None


class NoOptions(_Options):
    """``none``: no options."""


MODELS: dict[str, type[_Options]] = {
    "lm": LMOptions,
    "lm_elastic": ElasticLMOptions,
    "iterative_jacobian": IterativeJacobianOptions,
    "ekf": EKFOptions,
    "ekf_elastic": ElasticEKFOptions,
    "mhe_elastic": MovingHorizonElasticOptions,
    "mhe_fading": FadingMovingHorizonOptions,
    "mhe_bank": MemoryBankOptions,
    "rl": RLOptions,
    "rl_bank": RLBankOptions,
    "none": NoOptions,
}


def check_options(kind: str, options: dict[str, Any]) -> BaseModel:
    """Validate ``options`` of calibrator ``kind``; raise ConfigError on the first bad one."""
    model = MODELS[kind]
    try:
        return model.model_validate(options)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        if err.get("type") == "extra_forbidden":
            msg = f"unknown option for kind '{kind}'; valid: {list(model.model_fields)}"
        elif not field:  # a check across options names its option first: "name: why"
            text = str(err.get("msg", "invalid options")).removeprefix("Value error, ")
            name, sep, why = text.partition(": ")
            field, msg = (name, why) if sep and name.isidentifier() else ("", text)
        else:
            msg = f"{err.get('msg', 'invalid value')} (got {echo(err.get('input'))})"
        raise ConfigError(None, f"options.{field}".rstrip("."), msg) from None
