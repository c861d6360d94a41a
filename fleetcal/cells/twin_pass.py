"""One compiled call for the twin's whole pass: payloads, torques, deflected links, tool points.

TwinModel.compliant_tool_positions did this as a dozen Python steps around four MuJoCo calls;
this kernel does the same steps in the same order with the same kernels (twin_kernels,
unmodelled_kernels) and calls MuJoCo through mujoco_calls, so its output is bitwise the
Python path's (tests/cells/test_twin_pass.py).
"""

from __future__ import annotations

import mujoco
import numba as nb
import numpy as np

from fleetcal.cells import mujoco_calls, twin_kernels, unmodelled_kernels
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.mujoco_calls import COM_POS, KINEMATICS, RNE, call_model_data, call_rne
from fleetcal.cells.twin_kernels import write_link_angles, write_payloads
from fleetcal.cells.unmodelled_kernels import bending_shift

JIT = {"cache": True, "nogil": True, "fastmath": False}
NJ = 6


def pass_views(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, ...]:
    """The model's and data's arrays compliant_pass reads and writes, after the model and
    data: body_mass, body_inertia, qpos, qvel, qacc, site_xpos, xipos, xpos, gravity. Views
    into MuJoCo's buffers, valid while model and data live (a copy must take its own)."""
    m, d = model, data
    gravity = np.asarray(m.opt.gravity, float)
    return (m.body_mass, m.body_inertia, d.qpos, d.qvel, d.qacc, d.site_xpos, d.xipos, d.xpos,
            gravity)  # fmt: skip


@nb.njit(**JIT)
def compliant_pass(
    fn, model, data, masses, payload_ids, min_mass, radius, body_mass, body_inertia,
    q_enc, qvel, qacc, moving, accelerating, qadr, qpos, dof_vel, dof_acc, torque,
    stiffness, breaks, band, compliance_on, backlash_on, site_xpos, site_ids,
    bends, bend_ids, ei, bend_scale, xipos, xpos, gravity,
):  # fmt: skip
    """Tool points (A, S, 3) of the twin at model/data (addresses) for encoder angles q_enc
    (A, S, 6) with payload masses (A, S): TwinModel._torques (joint velocities and
    accelerations where moving / accelerating), twin_kernels.write_link_angles, kinematics
    again, then the links' bending where bends."""
    write_payloads(masses, payload_ids, min_mass, radius, body_mass, body_inertia)
    A, S = q_enc.shape[0], q_enc.shape[1]
    dof_vel[:] = 0.0
    dof_acc[:] = 0.0
    for r in range(A):
        for s in range(S):
            for j in range(NJ):
                k = qadr[r, s, j]  # hinges only: a joint's qpos and dof addresses agree
                qpos[k] = q_enc[r, s, j]
                if moving:
                    dof_vel[k] = qvel[r, s, j]
                if accelerating:
                    dof_acc[k] = qacc[r, s, j]
    call_model_data(fn[KINEMATICS], model, data)
    call_model_data(fn[COM_POS], model, data)
    call_rne(fn[RNE], model, data, 1 if accelerating else 0, torque.ctypes.data)
    write_link_angles(
        q_enc, torque, qadr, stiffness, breaks, band, compliance_on, backlash_on, qpos
    )
    call_model_data(fn[KINEMATICS], model, data)
    out = np.empty((A, S, 3))
    for r in range(A):
        for s in range(S):
            for i in range(3):
                out[r, s, i] = site_xpos[site_ids[r, s], i]
    if bends:
        shift = bending_shift(
            body_mass, xipos, xpos, site_xpos, bend_ids, site_ids, ei, bend_scale, gravity
        )
        for r in range(A):
            for s in range(S):
                for i in range(3):
                    out[r, s, i] = out[r, s, i] + shift[r, s, i]
    return out


# Kernels here use kernels or constants of these modules: an edit there recompiles them
# (kernel_cache).
depends_on(globals(), mujoco_calls, twin_kernels, unmodelled_kernels)
