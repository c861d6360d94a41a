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
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.validation import validate_document
from fleetcal.cells.yaml_source import load_yaml

N_JOINTS = 6
BUILTIN_ROBOTS = ("ur5", "irb120")
PARALLEL_TOL_RAD = np.deg2rad(1.0)


class _JointFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    a_m: float
    alpha_deg: float
    d_m: float
    offset_deg: float = 0.0
    sign: int = 1
    limits_deg: tuple[float, float]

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
        return v


def _six_positive(v: list[float]) -> list[float]:
    if len(v) != N_JOINTS:
        raise ValueError(f"expected {N_JOINTS} values, one per joint, got {len(v)}")
    if any(x <= 0 for x in v):
        raise ValueError("every value must be > 0")
    return v


class _Workspace(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]

    @field_validator("size_m")
    @classmethod
    def _positive(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(x <= 0 for x in v):
            raise ValueError("every edge must be > 0")
        return v


class _RobotFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str
    source: str = ""
    joints: list[_JointFile]
    link_radii_m: list[float]
    link_masses_kg: list[float]
    joint_stiffness_nm_per_rad: list[float]
    max_effort_nm: Any = None  # rejected below: the twin never limits joint torque
    rated_payload_kg: float = Field(ge=0)
    repeatability_mm: float = Field(gt=0)
    tool_point_m: tuple[float, float, float]
    workspace: _Workspace

    @field_validator("joints")
    @classmethod
    def _joints(cls, v: list[_JointFile]) -> list[_JointFile]:
        if len(v) != N_JOINTS:
            raise ValueError(f"expected {N_JOINTS} joints (6-axis serial arm), got {len(v)}")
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

    _radii = field_validator("link_radii_m")(_six_positive)
    _masses = field_validator("link_masses_kg")(_six_positive)
    _stiff = field_validator("joint_stiffness_nm_per_rad")(_six_positive)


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
    """A built-in name (`ur5`, `irb120`) or a path to a robot file."""
    if model in BUILTIN_ROBOTS:
        return _builtin(model)
    p = Path(model)
    if not p.is_absolute() and relative_to is not None and not p.exists():
        p = relative_to / p
    if not p.exists():
        raise ConfigError(
            p, "model", f"robot file not found (built-in robots: {', '.join(BUILTIN_ROBOTS)})"
        )
    return load_robot_file(p)
