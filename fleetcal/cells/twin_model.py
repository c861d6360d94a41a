"""The MuJoCo digital twin of a cell: the ground truth of where every tool point is.

One compiled model holds, for every arm of the cell, `slots` replicas of its kinematic tree, so
a whole iteration's poses (measurement + validation) for every arm cost four MuJoCo calls
instead of four per pose. The TRUE geometry (with errors, thermal expansion, wear) is written
into the compiled model's body_pos/body_quat; gravity and inverse-dynamics torques come from
MuJoCo's recursive Newton-Euler with the current payload.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict

import mujoco
import numpy as np

from fleetcal.cells import twin_kernels
from fleetcal.cells.arm_list_memo import arms_memo
from fleetcal.cells.bending import bending_shift
from fleetcal.cells.body_chain import body_transforms, mat_to_quat
from fleetcal.cells.geometry import link_capsules
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.mujoco_calls import FUNCTIONS
from fleetcal.cells.robot import N_JOINTS
from fleetcal.cells.twin_pass import compliant_pass, pass_views

PAYLOAD_COM_M = 0.05  # payload centre of mass along the flange z axis
PAYLOAD_RADIUS_M = 0.04
MIN_MASS = 1e-6


def _add_arm(spec: mujoco.MjSpec, geom: ArmGeometry, prefix: str) -> None:
    pos, quat, tool = body_transforms(geom, np.zeros(39))
    parent = spec.worldbody.add_body(name=f"{prefix}base", pos=pos[0], quat=quat[0])
    caps = link_capsules(geom.robot)
    for j in range(N_JOINTS):
        body = parent.add_body(name=f"{prefix}link{j + 1}", pos=pos[j + 1], quat=quat[j + 1])
        body.add_joint(
            name=f"{prefix}joint{j + 1}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, float(geom.robot.sign[j])],
        )
        c = caps[j]
        common = {"mass": c.mass, "contype": 0, "conaffinity": 0, "name": f"{prefix}geom{j + 1}"}
        if c.is_sphere:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[c.radius, 0, 0], **common)
        else:
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                fromto=np.concatenate([c.p0, c.p1]),
                size=[c.radius, 0, 0],
                **common,
            )
        parent = body
    flange = parent.add_body(name=f"{prefix}flange", pos=pos[7], quat=quat[7])
    flange.add_site(name=f"{prefix}tool", pos=tool)
    payload = flange.add_body(name=f"{prefix}payload", pos=[0, 0, PAYLOAD_COM_M])
    payload.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[PAYLOAD_RADIUS_M, 0, 0],
        mass=1.0,
        contype=0,
        conaffinity=0,
    )


def build_spec(arms: list[ArmGeometry], slots: int) -> mujoco.MjSpec:
    """MJCF of the cell: arm a, replica s is prefixed `arm{a}_s{s}/`."""
    spec = mujoco.MjSpec()
    spec.modelname = "fleetcal_cell"
    for a, geom in enumerate(arms):
        for s in range(slots):
            _add_arm(spec, geom, f"arm{a}_s{s}/")
    return spec


COMPILED_LAYOUTS = 64  # compiled cell models kept (a layout = arms' geometry + slots)
_compiled_layouts: OrderedDict[bytes, tuple[mujoco.MjModel, tuple[np.ndarray, ...]]] = OrderedDict()
_compiled_placement: dict[bytes, bytes] = {}  # layout key -> the base poses it was built with
SPARES = 2  # released (model, data) pairs kept per layout for the next twin
SPARE_LAYOUTS = 16  # layouts with spares kept (the most recently released)
# Released (model, data, vetted) of each layout: vetted says a pass went through the bindings
# on that model (TwinModel._vetted), which a restored copy keeps: the calls' failures depend
# on the model, not on the angles or the truth written into it.
_spares: OrderedDict[bytes, list[tuple[mujoco.MjModel, mujoco.MjData, bool]]] = OrderedDict()
# What a twin writes into its model (TwinModel's methods, CellSimulation's payload centre of
# mass): a released model is restored from the pristine one in these fields only.
WRITTEN_FIELDS = ("body_pos", "body_quat", "site_pos", "body_mass", "body_inertia")


def _layout_key(arms: list[ArmGeometry], slots: int, placement: bool = True) -> bytes:
    """Digest of everything build_spec reads: DH tables, signs, link shapes, tool, and the
    bases' poses unless placement is False."""
    h = hashlib.blake2b(f"{slots} {placement}".encode(), digest_size=16)
    for g in arms:
        rb = g.robot
        for v in (rb.a, rb.d, rb.alpha, rb.offset, rb.sign, rb.link_radii, rb.link_masses,
                  rb.tool_point):  # fmt: skip
            h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    if placement:
        h.update(_placement_key(arms))
    return h.digest()


def _placement_key(arms: list[ArmGeometry]) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for g in arms:
        for v in (g.base_position, g.base_rotation):
            h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


def _compiled(arms: list[ArmGeometry], slots: int, key: bytes) -> tuple[mujoco.MjModel, tuple]:
    """The layout's compiled model (never written to) and its index arrays body_ids
    (A, S, 8), qadr (A, S, 6), site_ids (A, S), payload_ids (A, S). Compiling costs tens of
    ms per arm, so it happens once per layout (key: _layout_key); every episode's truth is
    written into a copy."""
    hit = _compiled_layouts.get(key)
    if hit is not None:
        _compiled_layouts.move_to_end(key)
        return hit
    m = build_spec(arms, slots).compile()
    A, S = len(arms), slots
    name2id = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
    B = mujoco.mjtObj.mjOBJ_BODY
    body_ids = np.zeros((A, S, N_JOINTS + 2), dtype=int)
    qadr = np.zeros((A, S, N_JOINTS), dtype=int)
    site_ids = np.zeros((A, S), dtype=int)
    payload_ids = np.zeros((A, S), dtype=int)
    names = ["base"] + [f"link{j + 1}" for j in range(N_JOINTS)] + ["flange"]
    for a in range(A):
        for s in range(S):
            p = f"arm{a}_s{s}/"
            body_ids[a, s] = [name2id(B, p + n) for n in names]
            for j in range(N_JOINTS):
                jid = name2id(mujoco.mjtObj.mjOBJ_JOINT, f"{p}joint{j + 1}")
                qadr[a, s, j] = m.jnt_qposadr[jid]
            site_ids[a, s] = name2id(mujoco.mjtObj.mjOBJ_SITE, p + "tool")
            payload_ids[a, s] = name2id(B, p + "payload")
    _compiled_layouts[key] = (m, (body_ids, qadr, site_ids, payload_ids))
    _compiled_placement[key] = _placement_key(arms)
    if len(_compiled_layouts) > COMPILED_LAYOUTS:
        gone, _ = _compiled_layouts.popitem(last=False)
        _spares.pop(gone, None)
        _compiled_placement.pop(gone, None)
    return _compiled_layouts[key]


def _nominal_tables(arms: list[ArmGeometry]) -> tuple[np.ndarray, ...]:
    """The arms' nominal a, d, alpha, offset, tool point, base positions and base quaternions
    stacked (twin_kernels.write_bodies reads them; kept writeable, as the kernels were
    compiled for, and never written)."""
    stack = lambda attr: np.stack([getattr(g.robot, attr) for g in arms])  # noqa: E731
    tables = tuple(
        np.ascontiguousarray(v, dtype=float)
        for v in (
            stack("a"),
            stack("d"),
            stack("alpha"),
            stack("offset"),
            stack("tool_point"),
            np.stack([g.base_position for g in arms]),
            np.stack([mat_to_quat(g.base_rotation) for g in arms]),
        )
    )
    return tables


def _model_and_data(
    key: bytes, pristine: mujoco.MjModel
) -> tuple[mujoco.MjModel, mujoco.MjData, bool]:
    """A private model of the layout, its data and whether it is vetted: a released pair
    restored to the pristine state where one is spare (a copy and a fresh MjData cost a
    4-arm reset 3 ms), else new (not vetted)."""
    pool = _spares.get(key)
    if pool:
        model, data, vetted = pool.pop()
        for f in WRITTEN_FIELDS:
            np.copyto(getattr(model, f), getattr(pristine, f))
        mujoco.mj_resetData(model, data)
        return model, data, vetted
    model = copy.deepcopy(pristine)
    return model, mujoco.MjData(model), False


class TwinModel:
    """Compiled cell twin with named index arrays (arm, slot, ...)."""

    def __init__(self, arms: list[ArmGeometry], slots: int, any_base: bool = False) -> None:
        """any_base: share the compiled model of arms of the same types on other bases (the
        caller writes the geometry, bases included, before every use: set_geometry_all); a
        model built for other bases starts at these arms' nominal geometry."""
        self.arms = arms
        self.slots = slots
        memo = arms_memo(arms)
        if ("twin", slots, any_base) not in memo:
            memo["twin", slots, any_base] = (
                _layout_key(arms, slots, placement=not any_base),
                _placement_key(arms),
                _nominal_tables(arms),
            )
        self._key, placement, self._nominal = memo["twin", slots, any_base]
        pristine, ids = _compiled(arms, slots, self._key)
        # A private copy of the layout's compiled model: this twin writes its truth into it.
        self.model, self.data, vetted = _model_and_data(self._key, pristine)
        m = self.model
        A = len(arms)
        self.body_ids, self.qadr, self.site_ids, self.payload_ids = (v.copy() for v in ids)
        self._torque = np.zeros(m.nv)
        self._views: tuple[np.ndarray, ...] | None = None  # twin_pass.pass_views, cached
        self._vetted = vetted  # a pass went through the bindings: the kernel may take over
        self._no_motion = np.zeros((0, 0, N_JOINTS))
        self._no_bending = (np.zeros((0, 0, 8), dtype=int), np.zeros((0, 6)), np.zeros(0))
        self.set_payloads(np.zeros(A))
        if any_base and _compiled_placement.get(self._key) != placement:
            self.set_geometry_all(np.zeros((A, 39)), np.ones(A))

    def __getstate__(self) -> dict:
        """Pickled and deep-copied without the cached views: they would alias the old
        model's arrays, not the copy's."""
        return {**self.__dict__, "_views": None}

    def release(self) -> None:
        """Hand the model and data to the next twin of this layout (an episode that is over
        calls this); this twin cannot be used afterwards."""
        if self.model is None:
            return
        pool = _spares.setdefault(self._key, [])
        _spares.move_to_end(self._key)
        if len(_spares) > SPARE_LAYOUTS:
            _spares.popitem(last=False)
        if len(pool) < SPARES:
            pool.append((self.model, self.data, self._vetted))
        self.model = self.data = None  # type: ignore[assignment]

    def set_geometry_all(self, x_true: np.ndarray, length_scale: np.ndarray) -> None:
        """Write every arm's true parameters x_true (A, 39) and thermal length scale (A,)
        into all its replicas (twin_kernels.write_bodies)."""
        self._write_bodies(None, x_true, length_scale)

    def set_geometry(self, arm: int, x_true: np.ndarray, length_scale: float = 1.0) -> None:
        """Write arm's true geometric parameters (and thermal length scale) into the model."""
        self._write_bodies(slice(arm, arm + 1), np.asarray(x_true)[None], np.array([length_scale]))

    def _write_bodies(self, arms: slice | None, x: np.ndarray, scale: np.ndarray) -> None:
        """arms None: every arm, without slicing nine arrays every iteration."""
        m = self.model
        nominal, body_ids, site_ids = self._nominal, self.body_ids, self.site_ids
        if arms is not None:
            nominal = tuple(v[arms] for v in nominal)
            body_ids, site_ids = body_ids[arms], site_ids[arms]
        twin_kernels.write_bodies(
            *nominal,
            np.ascontiguousarray(x, dtype=float),
            np.ascontiguousarray(scale, dtype=float),
            body_ids,
            site_ids,
            m.body_pos,
            m.body_quat,
            m.site_pos,
        )

    def set_payloads(self, masses: np.ndarray) -> None:
        """Payload mass (kg) per arm (A,) or per arm and slot (A, S): a sphere at the flange."""
        mm = np.asarray(masses, float)
        if mm.ndim == 1:
            mm = np.repeat(mm[:, None], self.slots, axis=1)
        m = self.model
        twin_kernels.write_payloads(
            np.ascontiguousarray(mm),
            self.payload_ids,
            MIN_MASS,
            PAYLOAD_RADIUS_M,
            m.body_mass,
            m.body_inertia,
        )

    def joint_torques(
        self, q: np.ndarray, qvel: np.ndarray | None = None, qacc: np.ndarray | None = None
    ) -> np.ndarray:
        """Torques (A, S, 6) that hold q (gravity) or drive (q, qvel, qacc) (inverse dynamics)."""
        self._torques(q, qvel, qacc)
        return self._torque[self.qadr]

    def _torques(self, q: np.ndarray, qvel: np.ndarray | None, qacc: np.ndarray | None) -> None:
        """joint_torques into self._torque (nv,), MuJoCo's dof order."""
        m, d = self.model, self.data
        d.qpos[self.qadr] = q
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        if qvel is not None:
            d.qvel[self.qadr] = qvel
        if qacc is not None:
            d.qacc[self.qadr] = qacc
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_rne(m, d, int(qacc is not None), self._torque)

    def compliant_tool_positions(
        self,
        q_enc: np.ndarray,
        qvel: np.ndarray | None,
        qacc: np.ndarray | None,
        stiffness: np.ndarray,
        breaks: np.ndarray,
        band: np.ndarray,
        compliance_on: np.ndarray,
        backlash_on: np.ndarray,
    ) -> np.ndarray:
        """Tool points (A, S, 3) where encoders read q_enc (A, S, 6): MuJoCo's holding (or
        inverse-dynamics) torques twist the links (three-segment stiffness (A, 6, 3), limit
        torques breaks (A, 6, 2)) and push them to the side of the dead band band (A, 6)
        (twin_kernels.write_link_angles)."""
        self._torques(q_enc, qvel, qacc)
        twin_kernels.write_link_angles(
            q_enc,
            self._torque,
            self.qadr,
            stiffness,
            breaks,
            band,
            compliance_on,
            backlash_on,
            self.data.qpos,
        )
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_ids]

    def deflected_tool_positions(
        self,
        masses: np.ndarray,
        q_enc: np.ndarray,
        qvel: np.ndarray | None,
        qacc: np.ndarray | None,
        compliance: tuple[np.ndarray, ...],
        bending: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        compiled: bool = True,
    ) -> np.ndarray:
        """Tool points (A, S, 3) with payload masses (A,) or (A, S) (set_payloads), the
        links deflected at encoder angles q_enc (compliant_tool_positions: compliance is its
        stiffness, breaks, band, compliance_on, backlash_on) and bent (bending: the ids, ei
        and scale of bending.bending_shift, None for none).

        One compiled call (twin_pass.compliant_pass) where mujoco_calls found MuJoCo's
        library, after this twin's first pass went through the bindings (mujoco_calls says
        why); else, or with compiled=False (the reference the tests compare), the Python
        steps. The kernel trusts its shapes, so they are checked here."""
        masses = np.asarray(masses, float)
        if masses.ndim == 1:
            masses = np.repeat(masses[:, None], self.slots, axis=1)
        q_enc = np.ascontiguousarray(q_enc, dtype=float)
        shape = self.qadr.shape
        moving = [v for v in (qvel, qacc) if v is not None]
        if (
            q_enc.shape != shape
            or masses.shape != shape[:2]
            or any(np.shape(v) != shape for v in moving)
        ):
            got = [q_enc.shape, masses.shape, *(np.shape(v) for v in moving)]
            raise ValueError(f"twin pass: angles, masses (and motion) {got}, expected {shape}")
        if FUNCTIONS is None or not compiled or not self._vetted:
            self.set_payloads(masses)
            pos = self.compliant_tool_positions(q_enc, qvel, qacc, *compliance)
            if bending is not None:
                m, d = self.model, self.data
                pos = pos + bending_shift(m, d, bending[0], self.site_ids, *bending[1:])
            self._vetted = True  # MuJoCo ran these calls on this model without an error
            return pos
        if self._views is None:
            self._views = pass_views(self.model, self.data)
        body_mass, body_inertia, qpos, dof_vel, dof_acc, site_xpos, xipos, xpos, g = self._views
        stiffness, breaks, band, c_on, b_on = compliance
        ids, ei, scale = self._no_bending if bending is None else bending
        none = self._no_motion
        return compliant_pass(
            FUNCTIONS, self.model._address, self.data._address, masses, self.payload_ids,
            MIN_MASS, PAYLOAD_RADIUS_M, body_mass, body_inertia, q_enc,
            none if qvel is None else np.ascontiguousarray(qvel, dtype=float),
            none if qacc is None else np.ascontiguousarray(qacc, dtype=float),
            qvel is not None, qacc is not None, self.qadr, qpos, dof_vel, dof_acc,
            self._torque, stiffness, breaks, band, c_on, b_on, site_xpos, self.site_ids,
            bending is not None, ids, ei, scale, xipos, xpos, g,
        )  # fmt: skip

    @property
    def vetted(self) -> bool:
        """Whether the compiled pass may run: MuJoCo's library was found and a pass went
        through the bindings on this model (deflected_tool_positions says why), which this
        twin still holds (a released twin's model may be another's now)."""
        return FUNCTIONS is not None and self._vetted and self.model is not None

    def geometry_arrays(self) -> tuple[np.ndarray, ...]:
        """write_bodies' nominal arrays and index arrays, in its order (before x)."""
        return (*self._nominal, self.body_ids, self.site_ids)

    def pass_arguments(
        self,
        compliance: tuple[np.ndarray, ...],
        bending: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> tuple:
        """compliant_pass's arguments that stay the same all episode, as front_pass reads
        them; compliance is stiffness, breaks, compliance_on, backlash_on (the band is the
        truth stack's)."""
        if self._views is None:
            self._views = pass_views(self.model, self.data)
        body_mass, body_inertia, qpos, dof_vel, dof_acc, site_xpos, xipos, xpos, g = self._views
        stiffness, breaks, c_on, b_on = compliance
        ids, ei, scale = self._no_bending if bending is None else bending
        return (FUNCTIONS, self.model._address, self.data._address, self.payload_ids,
                MIN_MASS, PAYLOAD_RADIUS_M, body_mass, body_inertia, self._no_motion,
                self.qadr, qpos, dof_vel, dof_acc, self._torque, stiffness, breaks, c_on, b_on,
                site_xpos, self.site_ids, bending is not None, ids, ei, scale, xipos, xpos,
                g)  # fmt: skip

    def tool_positions(self, q: np.ndarray) -> np.ndarray:
        """True tool-site positions (A, S, 3) with the links at joint angles q (A, S, 6)."""
        m, d = self.model, self.data
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[self.site_ids].copy()
