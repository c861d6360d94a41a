"""A picture of a cell, rendered offscreen through dm_control's ``mujoco.Physics.render``.

The twin (twin_model.py) is built for computing: one replica per measurement slot, no
lights, no floor. This scene is built for looking: one visual replica per arm (the same
capsules, on the nominal geometry), a floor, the obstacles (an obstacle named ``table`` is drawn
as a table), the laser tracker and its line of sight to every arm's reflector, and arms
coloured by state:

| state               | colour             | meaning                                             |
|---------------------|--------------------|-----------------------------------------------------|
| ``in_tolerance``    | green arm          | true E_rms at or below the tolerance (0.5 mm)       |
| ``out_of_tolerance``| amber arm          | above it                                            |
| ``idle``            | grey arm           | no error known yet                                  |
| collision           | red base plinth    | poses were skipped this iteration: they would collide |

A sight line is green when every point reached the tracker, red when a neighbour blocked one.
Offscreen GL: ``MUJOCO_GL`` defaults to ``egl`` here (set ``osmesa`` for a pure-software
context); it must be chosen before dm_control is first imported.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from dm_control import mujoco as dm_mujoco

from fleetcal.cells.body_chain import body_transforms
from fleetcal.cells.geometry import link_capsules
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.scenario_schema import Obstacle

STATE_RGBA = {
    "in_tolerance": (0.20, 0.70, 0.30, 1.0),
    "out_of_tolerance": (0.95, 0.65, 0.10, 1.0),
    "idle": (0.60, 0.62, 0.65, 1.0),
}
PLINTH_RGBA = {False: (0.25, 0.25, 0.28, 1.0), True: (0.85, 0.12, 0.12, 1.0)}  # collided?
SIGHT_RGBA = {True: (0.1, 0.9, 0.2, 0.9), False: (0.95, 0.1, 0.1, 0.9)}
SIGHT_RADIUS_M = 0.006
TOLERANCE_MM = 0.5


def _xyaxes(pos: np.ndarray, target: np.ndarray) -> list[float]:
    f = target - pos
    f /= np.linalg.norm(f)
    right = np.cross(f, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    return [*right, *up]


def _fmt(v: Sequence[float]) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def scene_xml(
    arms: Sequence[ArmGeometry],
    obstacles: Sequence[Obstacle],
    tracker_m: Sequence[float],
    width: int = 960,
    height: int = 640,
) -> str:
    """MJCF of the picture: arms ``arm{a}/link{j}``, sight lines ``sight{a}``, camera
    ``overview`` looking at the cell from above one corner."""
    bases = np.array([g.base_position for g in arms], float)
    reach = max(g.robot.reach for g in arms)
    tracker = np.asarray(tracker_m, float)
    centre = np.array([bases[:, 0].mean(), bases[:, 1].mean(), 0.3])
    span = float(np.linalg.norm(bases.max(0)[:2] - bases.min(0)[:2]))
    extent = span + 1.6 * reach
    # look towards the tracker from the far side of the cell, so it stands in the background
    h = tracker[:2] - centre[:2]
    ang = np.arctan2(h[1], h[0]) + np.pi + np.radians(25) if np.linalg.norm(h) > 0.1 else -2.1
    extent = max(extent, 0.9 * float(np.linalg.norm(h)))
    look = np.array([np.cos(ang), np.sin(ang), 0.6])
    target = centre + 0.18 * (tracker - centre)
    cam = target + 1.25 * extent * look / np.linalg.norm(look)
    floor = max(4.0, 2 * extent, float(np.abs(tracker[:2] - centre[:2]).max()) + 1.0)
    parts = [
        "<mujoco model='fleetcal_cell_picture'>",
        f"<visual><global offwidth='{width}' offheight='{height}'/>"
        "<headlight ambient='0.4 0.4 0.4' diffuse='0.35 0.35 0.35' specular='0.05 0.05 0.05'/>"
        "<quality shadowsize='2048'/></visual>",
        "<asset><texture name='grid' type='2d' builtin='checker' width='512' height='512' "
        "rgb1='0.86 0.87 0.89' rgb2='0.78 0.79 0.82'/>"
        "<material name='floor' texture='grid' texrepeat='8 8' reflectance='0' specular='0.1'/>"
        "<texture name='sky' type='skybox' builtin='gradient' rgb1='0.95 0.96 0.98' "
        "rgb2='0.75 0.8 0.88' width='64' height='64'/></asset>",
        "<worldbody>",
        f"<light pos='{_fmt(centre + np.array([0.5, -1.0, 4.0]))}' dir='-0.1 0.2 -1' "
        "diffuse='0.55 0.55 0.55' specular='0.1 0.1 0.1' castshadow='true'/>",
        f"<geom name='floor' type='plane' size='{floor} {floor} 0.1' "
        f"pos='{_fmt([centre[0], centre[1], 0])}' material='floor'/>",
        f"<camera name='overview' pos='{_fmt(cam)}' xyaxes='{_fmt(_xyaxes(cam, target))}' "
        "fovy='40'/>",
    ]
    for o in obstacles:
        size = np.asarray(o.size_m, float) / 2
        rgba = "0.55 0.38 0.22 1" if o.name.lower().startswith("table") else "0.35 0.4 0.5 1"
        parts.append(
            f"<geom name='obstacle_{len(parts)}' type='box' pos='{_fmt(o.center_m)}' "
            f"size='{_fmt(size)}' rgba='{rgba}'/>"
        )
    # the tracker: tripod column and head
    parts += [
        f"<body name='tracker' pos='{_fmt(tracker)}'>",
        f"<geom type='cylinder' fromto='0 0 {-tracker[2]:.4g} 0 0 -0.12' size='0.03' "
        "rgba='0.2 0.2 0.22 1'/>",
        "<geom type='box' size='0.09 0.07 0.12' rgba='0.92 0.92 0.9 1'/>",
        "<geom type='sphere' size='0.05' pos='0 0 0.08' rgba='0.15 0.15 0.2 1'/></body>",
    ]
    for a, g in enumerate(arms):
        parts += _arm_xml(g, f"arm{a}/")
        parts.append(
            f"<body name='sight{a}' mocap='true'><geom name='sight{a}' type='capsule' "
            f"size='{SIGHT_RADIUS_M} 0.5' contype='0' conaffinity='0' rgba='0 1 0 0.8'/></body>"
        )
    parts.append("</worldbody></mujoco>")
    return "\n".join(parts)


def _arm_xml(g: ArmGeometry, prefix: str) -> list[str]:
    pos, quat, tool = body_transforms(g, np.zeros(39))
    caps = link_capsules(g.robot)
    out = [
        f"<body name='{prefix}base' pos='{_fmt(pos[0])}' quat='{_fmt(quat[0])}'>",
        f"<geom name='{prefix}plinth' type='cylinder' size='0.09 0.03' pos='0 0 0.03' "
        "rgba='0.25 0.25 0.28 1'/>",
    ]
    for j in range(N_JOINTS):
        c = caps[j]
        out.append(
            f"<body name='{prefix}link{j + 1}' pos='{_fmt(pos[j + 1])}' quat='{_fmt(quat[j + 1])}'>"
        )
        axis = [0.0, 0.0, float(g.robot.sign[j])]
        out.append(f"<joint name='{prefix}joint{j + 1}' type='hinge' axis='{_fmt(axis)}'/>")
        if c.is_sphere:
            out.append(f"<geom name='{prefix}geom{j + 1}' type='sphere' size='{c.radius}'/>")
        else:
            ft = _fmt(np.concatenate([c.p0, c.p1]))
            out.append(
                f"<geom name='{prefix}geom{j + 1}' type='capsule' fromto='{ft}' size='{c.radius}'/>"
            )
    out.append(f"<body name='{prefix}flange' pos='{_fmt(pos[7])}' quat='{_fmt(quat[7])}'>")
    out.append(f"<site name='{prefix}tool' pos='{_fmt(tool)}' size='0.015' rgba='0.9 0.9 0.1 1'/>")
    out.append("</body>" * (N_JOINTS + 2))
    return out


class CellRenderer:
    """Pictures of one cell: ``render(q, states, sight_clear) -> (H, W, 3) uint8``."""

    def __init__(
        self,
        arms: Sequence[ArmGeometry],
        obstacles: Sequence[Obstacle] = (),
        tracker_m: Sequence[float] = (2.5, 0.0, 1.0),
        width: int = 960,
        height: int = 640,
    ) -> None:
        self.n_arms, self.width, self.height = len(arms), int(width), int(height)
        self.tracker = np.asarray(tracker_m, float)
        xml = scene_xml(arms, obstacles, tracker_m, self.width, self.height)
        self.physics = dm_mujoco.Physics.from_xml_string(xml)
        m = self.physics.model
        named = self.physics.named.model
        self._qadr = np.array(
            [
                [named.jnt_qposadr[f"arm{a}/joint{j + 1}"] for j in range(N_JOINTS)]
                for a in range(self.n_arms)
            ]
        )
        self._geoms = [
            [m.name2id(f"arm{a}/geom{j + 1}", "geom") for j in range(N_JOINTS)]
            for a in range(self.n_arms)
        ]
        self._sight = [m.name2id(f"sight{a}", "geom") for a in range(self.n_arms)]
        self._plinth = [m.name2id(f"arm{a}/plinth", "geom") for a in range(self.n_arms)]
        self._mocap = [m.body_mocapid[m.name2id(f"sight{a}", "body")] for a in range(self.n_arms)]
        self._tool = [m.name2id(f"arm{a}/tool", "site") for a in range(self.n_arms)]

    def pose(self, q: np.ndarray) -> None:
        """Joint angles (A, 6) [rad] of every arm, then forward kinematics."""
        self.physics.data.qpos[self._qadr.reshape(-1)] = np.asarray(q, float).reshape(-1)
        self.physics.forward()

    def tool_points(self) -> np.ndarray:
        return np.array([self.physics.data.site_xpos[s] for s in self._tool])

    def render(
        self,
        q: np.ndarray,
        states: Sequence[str] | None = None,
        sight_clear: Sequence[bool] | None = None,
        collided: Sequence[bool] | None = None,
        camera: str | int = "overview",
    ) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the cell at joint angles ``q`` (A, 6)."""
        self.stage(q, states, sight_clear, collided)
        return self.physics.render(self.height, self.width, camera_id=camera)

    def stage(
        self,
        q: np.ndarray,
        states: Sequence[str] | None = None,
        sight_clear: Sequence[bool] | None = None,
        collided: Sequence[bool] | None = None,
    ) -> None:
        """Pose, colour and draw the sight lines, without rendering (``self.physics`` is then
        ready for any camera)."""
        self.pose(q)
        m = self.physics.model
        states = list(states) if states is not None else ["idle"] * self.n_arms
        sight = list(sight_clear) if sight_clear is not None else [True] * self.n_arms
        hit = list(collided) if collided is not None else [False] * self.n_arms
        for a in range(self.n_arms):
            rgba = STATE_RGBA.get(states[a], STATE_RGBA["idle"])
            for gid in self._geoms[a]:
                m.geom_rgba[gid] = rgba
            m.geom_rgba[self._plinth[a]] = PLINTH_RGBA[bool(hit[a])]
        for a, p in enumerate(self.tool_points()):
            _segment(self.physics, self._mocap[a], self._sight[a], self.tracker, p)
            m.geom_rgba[self._sight[a]] = SIGHT_RGBA[bool(sight[a])]
        self.physics.forward()  # the sight lines moved: recompute their poses


def _segment(physics: object, mocap: int, gid: int, p0: np.ndarray, p1: np.ndarray) -> None:
    """Stretch the capsule ``gid`` of mocap body ``mocap`` from p0 to p1."""
    d = p1 - p0
    half = float(np.linalg.norm(d)) / 2
    z = d / max(2 * half, 1e-9)
    w = 1.0 + z[2]
    quat = np.array([w, -z[1], z[0], 0.0]) if w > 1e-9 else np.array([0.0, 1.0, 0.0, 0.0])
    physics.data.mocap_pos[mocap] = (p0 + p1) / 2  # type: ignore[attr-defined]
    physics.data.mocap_quat[mocap] = quat / np.linalg.norm(quat)  # type: ignore[attr-defined]
    physics.model.geom_size[gid, 1] = half  # type: ignore[attr-defined]


def renderer_for(loaded: object, width: int = 960, height: int = 640) -> CellRenderer:
    """The picture scene of a LoadedScenario's cell."""
    cell = loaded.scenario.cell  # type: ignore[attr-defined]
    return CellRenderer(loaded.arms, cell.obstacles, cell.tracker.position_m, width, height)  # type: ignore[attr-defined]


def cell_frame(
    renderer: CellRenderer, cell: object, tolerance_mm: float = TOLERANCE_MM
) -> np.ndarray:
    """Picture of a CalibrationCell as it stands (see :func:`cell_view`)."""
    return renderer.render(*cell_view(cell, tolerance_mm))


def stage_cell(renderer: CellRenderer, cell: object, tolerance_mm: float = TOLERANCE_MM) -> None:
    """Stage the renderer's physics as the cell stands, for rendering with any camera."""
    renderer.stage(*cell_view(cell, tolerance_mm))


def cell_view(
    cell: object, tolerance_mm: float = TOLERANCE_MM
) -> tuple[np.ndarray, list[str], np.ndarray, np.ndarray]:
    """Joint angles, states and sight flags of a CalibrationCell as it stands: every arm at
    the last pose it measures in the current iteration (its first validation pose if none was
    delivered), coloured by its true E_rms against ``tolerance_mm``, plinths red where poses
    were skipped for collision, sight lines red where a neighbour blocked a point."""
    c = cell
    if getattr(c, "sim", None) is None:
        raise RuntimeError("reset() the cell before rendering it")
    q = np.array(c.validation_q[:, 0], float)  # type: ignore[attr-defined]
    out = c.outcome  # type: ignore[attr-defined]
    for a, batches in enumerate(out.batches):
        got = [b for b in batches if len(b)]
        if got:
            q[a] = got[-1].q[-1]
    e = np.asarray(c.e_rms_mm, float)  # type: ignore[attr-defined]
    states = [
        "idle"
        if not np.isfinite(v)
        else "in_tolerance"
        if v <= tolerance_mm
        else "out_of_tolerance"
        for v in e
    ]
    occluded = np.asarray(out.lost_occlusion) > 0
    return q, states, ~occluded, np.asarray(out.skipped_collision) > 0
