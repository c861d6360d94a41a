"""The scenario file schema. Unknown keys are errors; units sit in key names when not SI.

Every key is documented in docs/scenarios.md. Sections map one-to-one onto simulation parts:
cell (arms, obstacles, tracker), errors (initial geometric error magnitudes), effects
(non-geometric truth), poses (the measurement program), disturbances, calibrators, reward.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from fleetcal.cells.errors import echo
from fleetcal.cells.plain_numbers import refuse_lax_numbers

# Every float is finite (allow_inf_nan=False below) and bounded: a user file may hold 1e308.
Metres = Annotated[float, Field(ge=-100.0, le=100.0)]
Vec3 = tuple[Metres, Metres, Metres]
Degrees = Annotated[float, Field(ge=-360.0, le=360.0)]
Size = Annotated[float, Field(gt=0, le=100.0)]
NonNeg = Annotated[float, Field(ge=0, le=1e6)]
Pos = Annotated[float, Field(gt=0, le=1e9)]
Kg = Annotated[float, Field(ge=0, le=2000.0)]
Microns = Annotated[float, Field(gt=0, le=1e4)]
ErrDeg = Annotated[float, Field(ge=0, le=10.0)]
ErrMm = Annotated[float, Field(ge=0, le=100.0)]
Arcmin = Annotated[float, Field(ge=0, le=600.0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _plain_numbers(cls, data: Any) -> Any:
        return refuse_lax_numbers(cls, data)


class BasePose(_Strict):
    position_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: tuple[Degrees, Degrees, Degrees] = (0.0, 0.0, 0.0)


class Region(_Strict):
    """Box in the robot's base frame where the measured tool points lie."""

    center_m: Vec3
    size_m: tuple[Size, Size, Size]


class RobotEntry(_Strict):
    id: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    model: str = Field("ur5", min_length=1, max_length=1024)
    base: BasePose = BasePose()
    payload_kg: Kg = 0.0
    region: Region | None = None  # overrides poses.region for this arm


class Obstacle(_Strict):
    name: str = "obstacle"
    center_m: Vec3
    size_m: tuple[Size, Size, Size]


class TrackerSection(_Strict):
    position_m: Vec3 = (2.5, 0.0, 1.0)
    radial_um: Microns = 5.0
    transverse_um: Microns = 10.0
    growth_um_per_m: Annotated[float, Field(ge=0, le=1e3)] = 6.0
    outlier_rate: Annotated[float, Field(ge=0, le=0.5)] = 0.001
    dropout_rate: Annotated[float, Field(ge=0, lt=1)] = 0.0
    delay_iterations: Annotated[int, Field(ge=0, le=50)] = 0


class CellSection(_Strict):
    robots: list[RobotEntry] = Field(min_length=1)
    obstacles: list[Obstacle] = []
    tracker: TrackerSection = TrackerSection()
    min_clearance_m: Annotated[float, Field(ge=0, le=10.0)] = 0.02

    @field_validator("robots")
    @classmethod
    def _unique_ids(cls, v: list[RobotEntry]) -> list[RobotEntry]:
        ids = [r.id for r in v]
        if len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must be unique, got {ids}")
        return v


class ErrorsSection(_Strict):
    """1-sigma magnitudes of the initial (unknown) geometric errors."""

    joint_offset_deg: ErrDeg = 0.05
    length_mm: ErrMm = 0.3
    twist_deg: ErrDeg = 0.05
    beta_deg: ErrDeg = 0.05
    base_position_mm: ErrMm = 2.0
    base_rotation_deg: ErrDeg = 0.1
    tool_mm: ErrMm = 0.5


class ComplianceSection(_Strict):
    enabled: bool = True
    stiffness_scale: Annotated[float, Field(gt=0, le=1e3)] = 1.0
    spread: Annotated[float, Field(ge=0, lt=1)] = 0.2


class BacklashSection(_Strict):
    enabled: bool = True
    min_arcmin: Arcmin = 0.5
    max_arcmin: Arcmin = 2.0

    @model_validator(mode="after")
    def _order(self) -> BacklashSection:
        if self.max_arcmin < self.min_arcmin:
            raise ValueError("max_arcmin must be >= min_arcmin")
        return self


class ThermalSection(_Strict):
    enabled: bool = True
    alpha_per_K: Annotated[float, Field(ge=0, le=1e-3)] = 23e-6
    motor_rise_K: Annotated[float, Field(ge=0, le=200.0)] = 5.0
    tau_min_s: Pos = 1200.0
    tau_max_s: Pos = 3600.0

    @model_validator(mode="after")
    def _order(self) -> ThermalSection:
        if self.tau_max_s < self.tau_min_s:
            raise ValueError("tau_max_s must be >= tau_min_s")
        return self


class WearSection(_Strict):
    enabled: bool = True
    offset_deg_per_sqrt_h: NonNeg = 0.003
    backlash_arcmin_per_h: NonNeg = 0.05


class RepeatabilitySection(_Strict):
    enabled: bool = True
    scale: Annotated[float, Field(ge=0, le=1e3)] = 1.0


class TransmissionSection(_Strict):
    """Reducer transmission error (Harmonic Drive CSF/CSG, Nabtesco RV: ~1 arcmin p-p)."""

    enabled: bool = True
    accuracy_arcmin: NonNeg = 1.0
    gear_ratio: Pos = 100.0
    scale: NonNeg = 1.0


class HardeningSection(_Strict):
    """Three-segment stiffness K1 < K2 < K3 (catalogue shape); scale 0 = one constant k."""

    enabled: bool = True
    scale: Annotated[float, Field(ge=0, le=1)] = 1.0


class BendingSection(_Strict):
    """Euler-Bernoulli bending of the long links (hollow aluminium tubes)."""

    enabled: bool = True
    youngs_modulus_GPa: Pos = 70.0
    wall_mm: Pos = 3.0
    scale: NonNeg = 1.0


class RegistrationSection(_Strict):
    """Tracker-to-robot registration drift and reflector seating error."""

    enabled: bool = True
    drift_um_per_sqrt_h: NonNeg = 5.0
    drift_urad_per_sqrt_h: NonNeg = 2.0
    stand_alpha_per_K: NonNeg = 11.5e-6  # steel stand
    seating_um: NonNeg = 1.5
    scale: NonNeg = 1.0


class GradientSection(_Strict):
    """Links heat unequally; the one sensor sees the motor of joint 2 only."""

    enabled: bool = True
    spread: Annotated[float, Field(ge=0, le=1)] = 0.5


class EffectsSection(_Strict):
    compliance: ComplianceSection = ComplianceSection()
    backlash: BacklashSection = BacklashSection()
    thermal: ThermalSection = ThermalSection()
    wear: WearSection = WearSection()
    repeatability: RepeatabilitySection = RepeatabilitySection()
    transmission: TransmissionSection = TransmissionSection()
    hardening: HardeningSection = HardeningSection()
    bending: BendingSection = BendingSection()
    registration: RegistrationSection = RegistrationSection()
    gradient: GradientSection = GradientSection()

    @model_validator(mode="after")
    def _needs(self) -> EffectsSection:
        """Hardening shapes the compliance's stiffness and the gradient spreads the thermal
        motor rise: written out with the effect it needs switched off, it would do nothing."""
        for name, needs in (("hardening", "compliance"), ("gradient", "thermal")):
            mine, base = getattr(self, name), getattr(self, needs)
            if name in self.model_fields_set and mine.enabled and not base.enabled:
                raise ValueError(
                    f"{name}: needs {needs}.enabled, which is false, so it would change "
                    f"nothing; set {name}.enabled: false or switch {needs} on"
                )
        return self


UNMODELLED = ("transmission", "hardening", "bending", "registration", "gradient")


class ReadingsSection(_Strict):
    """What calibrators and policies are told: a temperature sensor and a declared payload."""

    temperature_noise_K: NonNeg = 0.05
    temperature_bias_K: NonNeg = 0.15
    temperature_lag_s: NonNeg = 120.0
    # The tracker's weather station (laser trackers carry one to correct the refractive index
    # of air): the cell's ambient air, which the tracker stand grows with.
    air_temperature_noise_K: NonNeg = 0.1
    air_temperature_lag_s: NonNeg = 60.0
    payload_mass_error: Annotated[float, Field(ge=0, le=0.5)] = 0.05
    payload_com_offset_mm: NonNeg = 10.0


TRAJECTORY_ONLY = {"speed_scale", "cycle_payload_kg"}  # what the other programs never read


class PosesSection(_Strict):
    program: Literal["static", "grid", "trajectory"] = "grid"
    per_iteration: Annotated[int, Field(ge=1, le=256)] = 8
    count: Annotated[int, Field(ge=1, le=4096)] = 64
    region: Region | None = None  # default: the robot file's workspace box
    speed_scale: Annotated[float, Field(ge=0, le=2)] = 1.0
    cycle_payload_kg: Kg = 0.0

    @model_validator(mode="after")
    def _distinct_per_iteration(self) -> PosesSection:
        """A static or grid iteration measures per_iteration distinct poses of the count; the
        trajectory's keys would be silently ignored on a program that stands still."""
        for name in sorted(self.model_fields_set & TRAJECTORY_ONLY):
            if self.program != "trajectory":
                raise ValueError(
                    f"{name}: applies to the trajectory program only; a {self.program} program "
                    "stands still at each pose and carries no cycle payload"
                )
        if self.program != "trajectory" and self.per_iteration > self.count:
            raise ValueError(
                f"per_iteration: {self.per_iteration} is more than the program's {self.count} "
                f"poses (count); an iteration measures distinct poses of a {self.program} program"
            )
        return self


class ValidationSection(_Strict):
    count: Annotated[int, Field(ge=3, le=1000)] = 30
    region_scale: Annotated[float, Field(gt=0, le=2)] = 1.0
    iso_cycles: Annotated[int, Field(ge=2, le=100)] = 30
    # A second held-out set outside the measured region: in the region x extrapolation_scale
    # box but not in the region itself (0 poses: none).
    extrapolation_count: Annotated[int, Field(ge=0, le=1000)] = 30
    extrapolation_scale: Annotated[float, Field(gt=1, le=3)] = 1.5


DisturbanceType = Literal[
    "thermal_ramp",
    "payload_change",
    "sensor_dropout",
    "joint_fault",
    "vibration",
    "comm_delay",
    "burst",
]


COMMON_DISTURBANCE_FIELDS = {"type", "start", "duration", "robots"}
#: the fields each disturbance type reads (cells/disturbances.py), besides the common ones
DISTURBANCE_FIELDS: dict[str, set[str]] = {
    "thermal_ramp": {"delta_K"},
    "payload_change": {"payload_kg"},
    "sensor_dropout": {"dropout_rate"},
    "joint_fault": {"joint", "offset_deg"},
    "vibration": {"amplitude_um"},
    "comm_delay": {"delay_iterations"},
    "burst": {"noise_factor", "outlier_rate", "amplitude_um"},
}


class Disturbance(_Strict):
    type: DisturbanceType
    start: Annotated[int, Field(ge=0)]
    duration: Annotated[int, Field(ge=0)] = 0
    robots: list[str] | Literal["all"] = "all"
    delta_K: Annotated[float, Field(ge=-200.0, le=200.0)] = 0.0
    payload_kg: Kg = 0.0
    dropout_rate: Annotated[float, Field(ge=0, le=1)] = 0.5
    joint: Annotated[int, Field(ge=1, le=6)] = 2
    offset_deg: Annotated[float, Field(ge=-180.0, le=180.0)] = 0.05
    amplitude_um: Annotated[float, Field(ge=0, le=1e4)] = 50.0
    delay_iterations: Annotated[int, Field(ge=0, le=50)] = 2
    noise_factor: Annotated[float, Field(ge=1, le=1e3)] = 5.0
    outlier_rate: Annotated[float, Field(ge=0, le=1)] = 0.05

    @field_validator("robots", mode="before")
    @classmethod
    def _all_or_a_list(cls, v: object) -> object:
        """A bare id would read as a one-robot list to some and as an error to others; an
        empty list would silently hit no robot: both are refused with the form expected."""
        if isinstance(v, str) and v != "all":
            example = f"[{v}]" if len(v) <= 20 else "[id]"
            raise ValueError(f"expected 'all' or a list of robot ids such as {example}")
        if isinstance(v, list) and not v:
            raise ValueError("an empty list hits no robot: name the robots, or leave it out (all)")
        return v

    @model_validator(mode="after")
    def _fields_of_its_type(self) -> Disturbance:
        """A field another type reads (delta_K on a joint_fault) would be silently ignored:
        a typo of the type, or of which disturbance it belongs to. A thermal ramp moves the
        cell's air, which every arm shares: a list of robots would be ignored too."""
        if self.type == "thermal_ramp" and self.robots != "all":
            raise ValueError(
                "robots: a thermal_ramp changes the cell's air temperature, which every arm "
                "shares; leave robots out (or write all)"
            )
        mine = DISTURBANCE_FIELDS[self.type]
        for name in sorted(self.model_fields_set - COMMON_DISTURBANCE_FIELDS - mine):
            raise ValueError(
                f"{name}: does not apply to a {self.type} disturbance "
                f"(its own fields: {sorted(mine)})"
            )
        return self


class CalibratorEntry(_Strict):
    name: str
    kind: Literal[
        "lm",
        "lm_elastic",
        "iterative_jacobian",
        "ekf",
        "ekf_elastic",
        "mhe_elastic",
        "mhe_fading",
        "mhe_bank",
        "rl",
        "rl_bank",
        "none",
    ]
    options: dict[str, Any] = {}

    @field_validator("name")
    @classmethod
    def _pickable(cls, name: str) -> str:
        """A row is picked by name with --calibrators (a comma list) and names output files."""
        if not name.strip() or name != name.strip():
            raise ValueError("a calibrator name is not empty, without leading or trailing space")
        bad = sorted({c for c in name if c in ",/\\" or not c.isprintable()})
        if bad:
            raise ValueError(f"a calibrator name has no {' '.join(map(repr, bad))}")
        return name


class RewardSection(_Strict):
    kind: Literal["multi_objective", "sparse", "time_weighted"] = "multi_objective"
    action_cost: NonNeg = 0.01
    trust_penalty: NonNeg = 0.1
    collision_penalty: NonNeg = 0.5


class OutputSection(_Strict):
    dir: str = "runs/{name}"
    plots: bool = True

    @field_validator("dir")
    @classmethod
    def _placeholders(cls, v: str) -> str:
        try:
            v.format(name="name")
        except (KeyError, IndexError, ValueError, AttributeError):
            raise ValueError(
                f"{v!r}: the only placeholder is {{name}} (the scenario's name); "
                "write braces as {{ and }}"
            ) from None
        return v


def _default_calibrators() -> list[CalibratorEntry]:
    return [
        CalibratorEntry(name="lm", kind="lm"),
        CalibratorEntry(name="iterative_jacobian", kind="iterative_jacobian"),
        CalibratorEntry(name="ekf", kind="ekf"),
    ]


class Scenario(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", max_length=128)  # names a folder
    description: str = ""
    tags: list[Annotated[str, Field(pattern=r"^[a-z0-9_]+$")]] = []  # suite categories
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    episodes: Annotated[int, Field(ge=1, le=10000)] = 10
    iterations: Annotated[int, Field(ge=1, le=100000)] = 40
    iteration_period_s: Annotated[float, Field(gt=0, le=1e6)] = 60.0
    hayati: bool = True
    cell: CellSection
    errors: ErrorsSection = ErrorsSection()
    effects: EffectsSection = EffectsSection()
    readings: ReadingsSection = ReadingsSection()
    poses: PosesSection = PosesSection()
    validation: ValidationSection = ValidationSection()
    disturbances: list[Disturbance] = []
    calibrators: list[CalibratorEntry] = Field(default_factory=_default_calibrators, min_length=1)
    reward: RewardSection = RewardSection()
    output: OutputSection = OutputSection()

    @model_validator(mode="after")
    def _references(self) -> Scenario:
        ids = {r.id for r in self.cell.robots}
        for i, d in enumerate(self.disturbances):
            if d.start >= self.iterations:
                raise ValueError(
                    f"disturbances.{i}.start: {d.start} never happens: iterations are "
                    f"0-{self.iterations - 1} (iterations: {self.iterations})"
                )
            if d.robots != "all":
                unknown = [r for r in d.robots if r not in ids]
                if unknown:
                    raise ValueError(
                        f"disturbances.{i}.robots: unknown robot(s) {unknown}; "
                        f"the cell has {sorted(ids)}"
                    )
        first: dict[str, int] = {}
        for j, c in enumerate(self.calibrators):
            i = first.setdefault(c.name, j)
            if i != j:  # the later one named: its line is the one to change
                raise ValueError(
                    f"calibrators.{j}.name: {echo(c.name)} already names calibrators.{i}; "
                    "calibrator names must be unique"
                )
        return self
