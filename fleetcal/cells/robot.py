"""Robot descriptions: built-in arms and user files share one YAML format.

A robot file describes any 6-axis serial arm in standard DH
(T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = sign_i * q_i + offset_i) plus the
physical data the twin needs. See fleetcal/cells/robots/ur5.yaml for a commented example.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.plain_numbers import refuse_lax_numbers
from fleetcal.cells.validation import validate_document
from fleetcal.cells.yaml_source import load_yaml

N_JOINTS = 6
BUILTIN_ROBOTS = ("ur5", "irb120")
PARALLEL_TOL_RAD = np.deg2rad(1.0)
MIN_RANGE_DEG = 10.0  # a joint's travel: no 6-axis arm has less (radians would be ~6)
RADIAN_LIMIT_DEG = 2.0 * np.pi + 0.01  # no arm's six joints all stop within +-6.3 degrees


# Every float is finite (allow_inf_nan=False) and within what a 6-axis arm can be.
Length = Annotated[float, Field(ge=-10.0, le=10.0)]
Angle = Annotated[float, Field(ge=-360.0, le=360.0)]
Limit = Annotated[float, Field(ge=-720.0, le=720.0)]
_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _JointFile(BaseModel):
    model_config = _STRICT

    @model_validator(mode="before")
    @classmethod
    def _plain_numbers(cls, data: Any) -> Any:
        return refuse_lax_numbers(cls, data)

    a_m: Length
    alpha_deg: Angle
    d_m: Length
    offset_deg: Angle = 0.0
    sign: int = Field(1, strict=True)
    limits_deg: tuple[Limit, Limit]

    @field_validator("alpha_deg", "offset_deg")
    @classmethod
    def _degrees(cls, v: float) -> float:
        # pi/2 or pi written where 90 or 180 was meant: no real arm twists by 1.57 degrees
        if v != 0.0 and min(abs(abs(v) - np.pi / 2), abs(abs(v) - np.pi)) < 1e-3:
            raise ValueError(f"{v:g} looks like radians; the field is in degrees (e.g. 90)")
        return v

    @field_validator("sign")
    @classmethod
    def _sign(cls, v: int) -> int:
        if v not in (-1, 1):
            raise ValueError("sign must be +1 or -1")
        return v

    @field_validator("limits_deg")
    @classmethod
    def _limits(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not v[0] < v[1]:
            raise ValueError("limits_deg must be [lower, upper] with lower < upper")
        if v[1] - v[0] < MIN_RANGE_DEG:
            raise ValueError(
                f"limits_deg [{v[0]:g}, {v[1]:g}] span {v[1] - v[0]:.3g} degrees, under "
                f"{MIN_RANGE_DEG:g}: degrees expected (radians?)"
            )
        return v


def _six_within(lo: float, hi: float):
    """Six values, one per joint, each in [lo, hi] (lo > 0)."""

    def check(v: list[float]) -> list[float]:
        if len(v) != N_JOINTS:
            raise ValueError(f"expected {N_JOINTS} values, one per joint, got {len(v)}")
        if any(not lo <= x <= hi for x in v):
            raise ValueError(f"every value must be in [{lo:g}, {hi:g}]")
        return v

    return check


class _Workspace(BaseModel):
    model_config = _STRICT

    @model_validator(mode="before")
    @classmethod
    def _plain_numbers(cls, data: Any) -> Any:
        return refuse_lax_numbers(cls, data)

    center_m: tuple[Length, Length, Length]
    size_m: tuple[Length, Length, Length]

    @field_validator("size_m")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(x <= 0 for x in v):
            raise ValueError("every edge must be > 0")
        return v


class _RobotFile(BaseModel):
    model_config = _STRICT

    @model_validator(mode="before")
    @classmethod
    def _plain_numbers(cls, data: Any) -> Any:
        return refuse_lax_numbers(cls, data)

    name: str = Field(min_length=1, max_length=200)
    source: str = ""
    joints: list[_JointFile] = Field(max_length=64)
    link_radii_m: list[float] = Field(max_length=64)
    link_masses_kg: list[float] = Field(max_length=64)
    joint_stiffness_nm_per_rad: list[float] = Field(max_length=64)
    max_effort_nm: Any = None  # rejected below: the twin never limits joint torque
    rated_payload_kg: float = Field(ge=0, le=2000.0)
    repeatability_mm: float = Field(ge=0.001, le=100.0)  # 1 um: below, metres were written
    tool_point_m: tuple[Length, Length, Length]
    workspace: _Workspace

    @field_validator("joints")
    @classmethod
    def _joints(cls, v: list[_JointFile]) -> list[_JointFile]:
        if len(v) != N_JOINTS:
            raise ValueError(f"expected {N_JOINTS} joints (6-axis serial arm), got {len(v)}")
        widest = max(max(abs(lo), abs(hi)) for lo, hi in (j.limits_deg for j in v))
        if widest <= RADIAN_LIMIT_DEG:  # +-6.2832 on every joint: 2 pi written for 360
            raise ValueError(
                f"every joint's limits_deg lie within +-{widest:g}: degrees expected "
                "(these look like radians)"
            )
        return v

    @field_validator("max_effort_nm")
    @classmethod
    def _unused(cls, v: Any) -> None:
        if v is not None:
            raise ValueError(
                "not used by fleetcal (the twin does not limit joint torque; joint compliance "
                "comes from joint_stiffness_nm_per_rad): remove the key"
            )
        return None

    # 1e-320 m radii once reached MuJoCo as a ValueError: 1 mm .. 1 m is any real arm
    _radii = field_validator("link_radii_m")(_six_within(1e-3, 1.0))
    _masses = field_validator("link_masses_kg")(_six_within(1e-3, 1e4))
    # N m/rad; real arms' joints are 1e3 - 1e6 (a value of 1 once moved the tool by 0.9 m)
    _stiff = field_validator("joint_stiffness_nm_per_rad")(_six_within(1e2, 1e10))


@dataclass(frozen=True)
class Robot:
    """Nominal description of one arm type (SI units, radians)."""

    name: str
    source: str
    a: np.ndarray
    alpha: np.ndarray
    d: np.ndarray
    offset: np.ndarray
    sign: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    link_radii: np.ndarray
    link_masses: np.ndarray
    stiffness: np.ndarray
    rated_payload: float
    repeatability: float
    tool_point: np.ndarray
    workspace_center: np.ndarray
    workspace_size: np.ndarray

    @property
    def parallel_joints(self) -> tuple[int, ...]:
        """Joints i whose z-axis is (near) parallel to joint i+1's: they get Hayati beta."""
        return tuple(
            i for i in range(N_JOINTS - 1) if abs(np.sin(self.alpha[i])) < np.sin(PARALLEL_TOL_RAD)
        )

    @property
    def reach(self) -> float:
        return float(
            np.sum(np.abs(self.a)) + np.sum(np.abs(self.d)) + np.linalg.norm(self.tool_point)
        )


def _from_file(spec: _RobotFile) -> Robot:
    j = spec.joints
    arr = np.asarray
    return Robot(
        name=spec.name,
        source=spec.source.strip(),
        a=arr([x.a_m for x in j], float),
        alpha=np.deg2rad([x.alpha_deg for x in j]),
        d=arr([x.d_m for x in j], float),
        offset=np.deg2rad([x.offset_deg for x in j]),
        sign=arr([x.sign for x in j], float),
        lower=np.deg2rad([x.limits_deg[0] for x in j]),
        upper=np.deg2rad([x.limits_deg[1] for x in j]),
        link_radii=arr(spec.link_radii_m, float),
        link_masses=arr(spec.link_masses_kg, float),
        stiffness=arr(spec.joint_stiffness_nm_per_rad, float),
        rated_payload=spec.rated_payload_kg,
        repeatability=spec.repeatability_mm * 1e-3,
        tool_point=arr(spec.tool_point_m, float),
        workspace_center=arr(spec.workspace.center_m, float),
        workspace_size=arr(spec.workspace.size_m, float),
    )


NEAR_AXIS_M = 0.010  # a tool point closer to the flange axis than this is warned about


def tool_point_warning(robot: Robot) -> str | None:
    """Why this arm's tool point limits its calibration, or None: a tracker only sees the
    point, and turning the last joint moves it by its distance from that joint's axis (the
    flange axis where link 6 has no a or alpha), so the last joint's offset is identified
    from that lever alone (the shipped arms' points sit 29-36 mm off the axis)."""
    px, py, pz = (float(v) for v in robot.tool_point)
    a6, alpha6 = float(robot.a[5]), float(robot.alpha[5])
    # The point seen from joint 6's axis (the DH link 6: Tx(a6) Rx(alpha6) after Rz, Tz).
    r = float(np.hypot(a6 + px, np.cos(alpha6) * py - np.sin(alpha6) * pz))
    if r < 1e-6:
        return (
            "tool_point_m lies on the flange axis: turning joint 6 does not move it, so joint 6's "
            "offset cannot be calibrated (one parameter fewer is identifiable); mount the point "
            "off the axis, as the shipped arms do (29-36 mm)"
        )
    if r < NEAR_AXIS_M:
        return (
            f"tool_point_m is {r * 1e3:.1f} mm from the flange axis: turning joint 6 barely moves "
            "it, so joint 6's offset is identified poorly; the shipped arms' points sit 29-36 mm "
            "off the axis"
        )
    return None


def load_robot_file(path: str | Path) -> Robot:
    """Load a robot file; errors name the file, line and field."""
    doc = load_yaml(path)
    return _from_file(validate_document(doc, _RobotFile))


@cache
def _builtin(name: str) -> Robot:
    ref = resources.files("fleetcal.cells.robots").joinpath(f"{name}.yaml")
    with resources.as_file(ref) as p:
        return load_robot_file(p)


def load_robot(model: str, relative_to: Path | None = None) -> Robot:
    """A built-in name (`ur5`, `irb120`) or a path to a robot file; a relative path is the
    scenario's folder's (relative_to) first, the working directory's only where the scenario's
    folder has no such file (as checkpoints are found)."""
    if model in BUILTIN_ROBOTS:
        return _builtin(model)
    p = Path(model)
    try:
        if not p.is_absolute() and relative_to is not None:
            beside = relative_to / p
            p = beside if beside.exists() or not p.exists() else p
        found = p.exists()
    except OSError as exc:  # e.g. a 1000-character name: "File name too long"
        raise ConfigError(None, "model", f"unusable robot file path: {exc.strerror}") from None
    if not found:
        near = [b for b in BUILTIN_ROBOTS if b == model.lower().replace("-", "")]
        hint = f"; did you mean '{near[0]}'?" if near else ""
        raise ConfigError(
            p,
            "model",
            f"robot file not found (built-in robots: {', '.join(BUILTIN_ROBOTS)}{hint})",
        )
    if p.is_dir():
        raise ConfigError(p, "model", "robot file expected, this is a folder")
    return load_robot_file(p)
