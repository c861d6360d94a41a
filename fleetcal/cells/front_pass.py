"""A cell iteration's truth, from the disturbances' state to the reflector points, in one call.

Why: CellSimulation.step ran this as six compiled kernels (the truth's step, the twin's
geometry, the poses' gather, the encoders, the twin's pass, the seen points) with some forty
lines of Python around them, and that Python was a third of a small cell's step. This kernel
calls the same kernels in the same order on the same arrays, so every value is bitwise the
six calls' (tests/cells/test_front_pass.py). It covers the common iteration: cyclic pose
programs (no joint motion), the compiled twin after a first pass through the bindings on
its MuJoCo model (in an earlier episode, for a reused model); CellSimulation keeps the
separate steps for the rest.

The tracker registration's drift and the temperature readings (TrackerRegistration.step and
rotation_and_shift, SensorBank.read) ride along: a few numpy calls each on 3-vectors, the
same formulas in the same order here. The registration's rotation of the points stays
numpy's (BLAS's fused multiply-adds give last bits a plain loop does not).

The arguments are the iteration's (k, the normals of wear, repeatability, registration and
sensors, the ambient temperature, the declared payloads, the faults, the vibration) and, once
per episode, the arrays the kernels read and write in place (`FrontArguments`), passed as
one tuple each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from fleetcal.cells import (
    kin_kernels,
    mdp_kernels,
    mujoco_calls,
    pose_kernels,
    raw_draws,
    reading_kernels,
    truth_kernels,
    twin_kernels,
    twin_pass,
    unmodelled_kernels,
)
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.pose_kernels import gather_cyclic
from fleetcal.cells.reading_kernels import seen_points
from fleetcal.cells.truth_kernels import step_twin_geometry
from fleetcal.cells.twin_kernels import write_bodies
from fleetcal.cells.twin_pass import compliant_pass
from fleetcal.cells.unmodelled_kernels import encoder_angles

JIT = {"cache": True, "nogil": True, "fastmath": False}


@nb.njit(**JIT)
def _registration_drift(on, translation, rotation, t_sigma, r_sigma, root, steps, stand_alpha,
                        origin_z, ambient):  # fmt: skip
    """TrackerRegistration.step with the 6 normals `steps` (translation and rotation in
    place), then rotation_and_shift: the skew matrix (3, 3) and the shift (3,)."""
    skew = np.zeros((3, 3))
    shift = np.empty(3)
    if not on:
        return skew, shift
    for i in range(3):
        translation[i] = translation[i] + steps[i] * t_sigma * root
        rotation[i] = rotation[i] + steps[3 + i] * r_sigma * root
    rx, ry, rz = rotation[0], rotation[1], rotation[2]
    skew[0, 1], skew[0, 2] = -rz, ry
    skew[1, 0], skew[1, 2] = rz, -rx
    skew[2, 0], skew[2, 1] = -ry, rx
    shift[0] = translation[0] + 0.0
    shift[1] = translation[1] + 0.0
    shift[2] = translation[2] + stand_alpha * origin_z * ambient
    return skew, shift


@nb.njit(**JIT)
def _sensor_read(lag_on, decay, bias, noise, lagged, true_k, z):
    """SensorBank.read: every lag one step towards true_k (lagged in place), then the
    readings with standard normals z."""
    out = np.empty(true_k.shape[0])
    for r in range(true_k.shape[0]):
        if lag_on:
            lagged[r] = true_k[r] + (lagged[r] - true_k[r]) * decay
        else:
            lagged[r] = true_k[r]
        out[r] = lagged[r] + bias[r] + noise * z[r]
    return out


@nb.njit(**JIT)
def front_pass(truth_args, geometry_args, pose_args, encoder_args, twin_args, seen_args,
               reading_args, k, wear_normals, ambient, payload_kg, fault, rep_normals,
               vibration, known, registration_steps, sensor_z, air_z):  # fmt: skip
    """Commanded angles q (A, S, 6), true tool points (A, S, 3), the measured slots' seen
    points and their offsets from the tracker (A, N, 3), whether the encoders' validation tail
    was reused (known: the tail buffers hold one), the registration's skew and shift, the true
    temperatures (A,), their readings (A,) and the air reading. As CellSimulation's separate
    steps:
    TruthStack.step_geometry, TwinModel.set_geometry_all, gather_cyclic into the pose
    template, the payloads times the mass factors, encoder_angles (or q + fault with no
    transmission error), compliant_pass without motion, seen_points."""
    (motor, motor_target, motor_decay, link, link_target, link_decay, wear_on, drift,
     wear_sigma, root, band, growth_step, x_geometric, gradient_on, alpha, a, d, tool,
     thermal_on) = truth_args  # fmt: skip
    x, scale = step_twin_geometry(
        motor, motor_target, motor_decay, link, link_target, link_decay, wear_on, drift,
        wear_normals, wear_sigma, root, band, growth_step, x_geometric, gradient_on, alpha, a,
        d, tool, thermal_on, ambient,
    )  # fmt: skip
    (a_nom, d_nom, alpha_nom, offset_nom, tool_nom, base_pos, base_quat, body_ids,
     body_site_ids, body_pos, body_quat, site_pos) = geometry_args  # fmt: skip
    write_bodies(a_nom, d_nom, alpha_nom, offset_nom, tool_nom, base_pos, base_quat, x, scale,
                 body_ids, body_site_ids, body_pos, body_quat, site_pos)  # fmt: skip
    q_template, table, lengths, n_meas, mass_factor = pose_args
    q = q_template.copy()
    gather_cyclic(table, lengths, k, n_meas, q)
    A, S = q.shape[0], q.shape[1]
    masses = np.empty((A, S))
    for r in range(A):
        for s in range(S):
            masses[r, s] = payload_kg[r] * mass_factor[r]
    te_on, tail_q, tail_out, orders, amplitude, phase, te_enabled = encoder_args
    reused = False
    if te_on:
        q_enc, reused = encoder_angles(
            q, fault, n_meas, tail_q, tail_out, known, orders, amplitude, phase, te_enabled
        )
    else:
        q_enc = np.empty((A, S, q.shape[2]))
        for r in range(A):
            for s in range(S):
                for j in range(q.shape[2]):
                    q_enc[r, s, j] = q[r, s, j] + fault[r, j]
    (fn, model, data, payload_ids, min_mass, radius, body_mass, body_inertia, none, qadr, qpos,
     dof_vel, dof_acc, torque, stiffness, breaks, c_on, b_on, site_xpos, site_ids, bends,
     bend_ids, ei, bend_scale, xipos, xpos, gravity) = twin_args  # fmt: skip
    truth = compliant_pass(
        fn, model, data, masses, payload_ids, min_mass, radius, body_mass, body_inertia, q_enc,
        none, none, False, False, qadr, qpos, dof_vel, dof_acc, torque, stiffness, breaks, band,
        c_on, b_on, site_xpos, site_ids, bends, bend_ids, ei, bend_scale, xipos, xpos, gravity,
    )  # fmt: skip
    sigma, origin = seen_args
    pts, rel = seen_points(truth, n_meas, rep_normals, sigma, vibration, origin)
    (reg_on, translation, rotation, t_sigma, r_sigma, reg_root, stand_alpha, s_lag_on,
     s_decay, s_bias, s_noise, s_lagged, a_lag_on, a_decay, a_bias, a_noise,
     a_lagged) = reading_args  # fmt: skip
    skew, shift = _registration_drift(
        reg_on, translation, rotation, t_sigma, r_sigma, reg_root, registration_steps,
        stand_alpha, origin[2], ambient,
    )  # fmt: skip
    temps = np.empty(A)
    for r in range(A):
        temps[r] = ambient + motor[r]
    sensed = _sensor_read(s_lag_on, s_decay, s_bias, s_noise, s_lagged, temps, sensor_z)
    air = np.empty(1)
    air[0] = ambient
    air_sensed = _sensor_read(a_lag_on, a_decay, a_bias, a_noise, a_lagged, air, air_z)
    return q, truth, pts, rel, reused, skew, shift, temps, sensed, air_sensed[0]


@dataclass
class FrontArguments:
    """The per-episode tuples front_pass reads: views of the truth stack's and the twin's
    arrays, so the kernel's writes are the objects' own. Rebuilt whenever the stack gathers
    its arrays again (CellSimulation drops it then), never pickled (views alias)."""

    truth: tuple
    geometry: tuple
    poses: tuple
    encoders: tuple
    twin: tuple
    seen: tuple
    readings: tuple

    def call(
        self,
        k: int,
        wear_normals: np.ndarray,
        ambient: float,
        payload_kg: np.ndarray,
        fault: np.ndarray,
        rep_normals: np.ndarray,
        vibration: np.ndarray,
        known: bool,
        registration_steps: np.ndarray,
        sensor_z: np.ndarray,
        air_z: np.ndarray,
    ) -> tuple:
        """front_pass on this episode's arrays and iteration k's inputs."""
        return front_pass(
            self.truth, self.geometry, self.poses, self.encoders, self.twin, self.seen,
            self.readings, k, wear_normals, ambient, payload_kg, fault, rep_normals, vibration,
            known, registration_steps, sensor_z, air_z,
        )  # fmt: skip


# Kernels here use kernels or constants of these modules: an edit there recompiles them
# (kernel_cache).
depends_on(
    globals(),
    kin_kernels,
    mdp_kernels,
    mujoco_calls,
    pose_kernels,
    raw_draws,
    reading_kernels,
    truth_kernels,
    twin_kernels,
    twin_pass,
    unmodelled_kernels,
)
