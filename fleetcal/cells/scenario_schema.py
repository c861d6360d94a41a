"""The scenario file schema. Unknown keys are errors; units sit in key names when not SI.

Every key is documented in docs/scenarios.md. Sections map one-to-one onto simulation parts:
cell (arms, obstacles, tracker), errors (initial geometric error magnitudes), effects
(non-geometric truth), poses (the measurement program), disturbances, calibrators, reward.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Vec3 = tuple[float, float, float]
NonNeg = Annotated[float, Field(ge=0)]
Pos = Annotated[float, Field(gt=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BasePose(_Strict):
    position_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)


class Region(_Strict):
    """Box in the robot's base frame where the measured tool points lie."""

    center_m: Vec3
    size_m: tuple[Pos, Pos, Pos]


class RobotEntry(_Strict):
    id: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    model: str = "ur5"
    base: BasePose = BasePose()
    payload_kg: NonNeg = 0.0
    region: Region | None = None  # overrides poses.region for this arm


class Obstacle(_Strict):
    name: str = "obstacle"
    center_m: Vec3
    size_m: tuple[Pos, Pos, Pos]


class TrackerSection(_Strict):
    position_m: Vec3 = (2.5, 0.0, 1.0)
    radial_um: Pos = 5.0
    transverse_um: Pos = 10.0
    growth_um_per_m: NonNeg = 6.0
    outlier_rate: Annotated[float, Field(ge=0, le=0.5)] = 0.001
    dropout_rate: Annotated[float, Field(ge=0, lt=1)] = 0.0
    delay_iterations: Annotated[int, Field(ge=0, le=50)] = 0


class CellSection(_Strict):
    robots: list[RobotEntry] = Field(min_length=1)
    obstacles: list[Obstacle] = []
    tracker: TrackerSection = TrackerSection()
    min_clearance_m: NonNeg = 0.02

    @field_validator("robots")
    @classmethod
    def _unique_ids(cls, v: list[RobotEntry]) -> list[RobotEntry]:
        ids = [r.id for r in v]
        if len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must be unique, got {ids}")
        return v


class ErrorsSection(_Strict):
    """1-sigma magnitudes of the initial (unknown) geometric errors."""

    joint_offset_deg: NonNeg = 0.05
    length_mm: NonNeg = 0.3
    twist_deg: NonNeg = 0.05
    beta_deg: NonNeg = 0.05
    base_position_mm: NonNeg = 2.0
    base_rotation_deg: NonNeg = 0.1
    tool_mm: NonNeg = 0.5


class ComplianceSection(_Strict):
    enabled: bool = True
    stiffness_scale: Pos = 1.0
    spread: Annotated[float, Field(ge=0, lt=1)] = 0.2


class BacklashSection(_Strict):
    enabled: bool = True
    min_arcmin: NonNeg = 0.5
    max_arcmin: NonNeg = 2.0

    @model_validator(mode="after")
    def _order(self) -> BacklashSection:
        if self.max_arcmin < self.min_arcmin:
            raise ValueError("max_arcmin must be >= min_arcmin")
        return self


class ThermalSection(_Strict):
    enabled: bool = True
    alpha_per_K: NonNeg = 23e-6
    motor_rise_K: NonNeg = 5.0
    tau_min_s: Pos = 1200.0
    tau_max_s: Pos = 3600.0


class WearSection(_Strict):
    enabled: bool = True
    offset_deg_per_sqrt_h: NonNeg = 0.003
    backlash_arcmin_per_h: NonNeg = 0.05


class RepeatabilitySection(_Strict):
    enabled: bool = True
    scale: NonNeg = 1.0


class EffectsSection(_Strict):
    compliance: ComplianceSection = ComplianceSection()
    backlash: BacklashSection = BacklashSection()
    thermal: ThermalSection = ThermalSection()
    wear: WearSection = WearSection()
    repeatability: RepeatabilitySection = RepeatabilitySection()


class PosesSection(_Strict):
    program: Literal["static", "grid", "trajectory"] = "grid"
    per_iteration: Annotated[int, Field(ge=1, le=256)] = 8
    count: Annotated[int, Field(ge=1, le=4096)] = 64
    region: Region | None = None  # default: the robot file's workspace box
    speed_scale: Annotated[float, Field(ge=0, le=2)] = 1.0
    cycle_payload_kg: NonNeg = 0.0


class ValidationSection(_Strict):
    count: Annotated[int, Field(ge=3, le=1000)] = 30
    region_scale: Annotated[float, Field(gt=0, le=2)] = 1.0
    iso_cycles: Annotated[int, Field(ge=2, le=100)] = 30


DisturbanceType = Literal[
    "thermal_ramp",
    "payload_change",
    "sensor_dropout",
    "joint_fault",
    "vibration",
    "comm_delay",
    "burst",
]


class Disturbance(_Strict):
    type: DisturbanceType
    start: Annotated[int, Field(ge=0)]
    duration: Annotated[int, Field(ge=0)] = 0
    robots: list[str] | Literal["all"] = "all"
    delta_K: float = 0.0
    payload_kg: NonNeg = 0.0
    dropout_rate: Annotated[float, Field(ge=0, le=1)] = 0.5
    joint: Annotated[int, Field(ge=1, le=6)] = 2
    offset_deg: float = 0.05
    amplitude_um: NonNeg = 50.0
    delay_iterations: Annotated[int, Field(ge=0, le=50)] = 2
    noise_factor: Annotated[float, Field(ge=1)] = 5.0
    outlier_rate: Annotated[float, Field(ge=0, le=1)] = 0.05


class CalibratorEntry(_Strict):
    name: str
    kind: Literal["lm", "lm_elastic", "iterative_jacobian", "ekf", "rl", "none"]
    options: dict[str, Any] = {}


class RewardSection(_Strict):
    kind: Literal["multi_objective", "sparse", "time_weighted"] = "multi_objective"
    action_cost: NonNeg = 0.01
    trust_penalty: NonNeg = 0.1
    collision_penalty: NonNeg = 0.5


class OutputSection(_Strict):
    dir: str = "runs/{name}"
    plots: bool = True


def _default_calibrators() -> list[CalibratorEntry]:
    return [
        CalibratorEntry(name="lm", kind="lm"),
        CalibratorEntry(name="iterative_jacobian", kind="iterative_jacobian"),
        CalibratorEntry(name="ekf", kind="ekf"),
    ]


class Scenario(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    description: str = ""
    tags: list[Annotated[str, Field(pattern=r"^[a-z0-9_]+$")]] = []  # suite categories
    seed: Annotated[int, Field(ge=0)] = 0
    episodes: Annotated[int, Field(ge=1, le=10000)] = 10
    iterations: Annotated[int, Field(ge=1, le=100000)] = 40
    iteration_period_s: Pos = 60.0
    hayati: bool = True
    cell: CellSection
    errors: ErrorsSection = ErrorsSection()
    effects: EffectsSection = EffectsSection()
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
            if d.robots != "all":
                unknown = [r for r in d.robots if r not in ids]
                if unknown:
                    raise ValueError(
                        f"disturbances.{i}.robots names unknown robot(s) {unknown}; "
                        f"the cell has {sorted(ids)}"
                    )
        names = [c.name for c in self.calibrators]
        if len(set(names)) != len(names):
            raise ValueError(f"calibrator names must be unique, got {names}")
        return self
