"""Compiled kernels of the twin's per-iteration bookkeeping around MuJoCo.

MuJoCo computes where the tool points are and which torques hold the arms; what surrounds
those calls (the true body transforms of every replica, the payload masses, the link angles
after compliance and backlash, the tracker's noise frame) used to be dozens of numpy calls on
arrays of a few hundred elements, costing more than MuJoCo itself. Each kernel here is one
call that reads and writes the compiled model's arrays in place. IEEE arithmetic (no
fastmath): the same inputs always give the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
NJ = 6


@nb.njit(**JIT)
def _axis_quat(angle, axis, out):
    """Quaternion (w, x, y, z) of a turn by angle about coordinate axis 0, 1 or 2."""
    out[:] = 0.0
    out[0] = np.cos(angle / 2)
    out[1 + axis] = np.sin(angle / 2)


@nb.njit(**JIT)
def _quat_mul(p, q, out):
    """Hamilton product p q into out (out may not alias p or q)."""
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    out[0] = pw * qw - px * qx - py * qy - pz * qz
    out[1] = pw * qx + px * qw + py * qz - pz * qy
    out[2] = pw * qy - px * qz + py * qw + pz * qx
    out[3] = pw * qz + px * qy - py * qx + pz * qw


@nb.njit(**JIT)
def write_bodies(
    a_nom, d_nom, alpha_nom, offset_nom, tool_nom, base_pos, base_quat,
    x, length_scale, body_ids, site_ids, body_pos, body_quat, site_pos,
):  # fmt: skip
    """True relative body transforms of A arms written into every replica of the model.

    x (A, 39) true parameters, length_scale (A,) thermal growth, body_ids (A, S, 8) (base,
    link1..6, flange), site_ids (A, S). Body k's pose relative to its parent makes the hinge
    of link j its local z axis and the chain equal the DH model with Hayati beta: base =
    base pose with the rotation error, link1 = Rz(theta0_1), link j+1 = (a_j, 0, d_j) with
    Rx(alpha_j) Ry(beta_j) Rz(theta0_{j+1}) (no Rz after the last link)."""
    A, S = body_ids.shape[0], body_ids.shape[1]
    pos = np.zeros((NJ + 2, 3))
    quat = np.zeros((NJ + 2, 4))
    t1, t2, t3, t4 = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    tool = np.empty(3)
    for r in range(A):
        s = length_scale[r]
        xr = x[r]
        _axis_quat(xr[35], 2, t1)
        _axis_quat(xr[34], 1, t2)
        _quat_mul(t1, t2, t3)
        _axis_quat(xr[33], 0, t1)
        _quat_mul(t3, t1, t4)  # Rz Ry Rx
        _quat_mul(t4, base_quat[r], quat[0])
        for i in range(3):
            pos[0, i] = base_pos[r, i] + xr[30 + i]
            tool[i] = tool_nom[r, i] * s + xr[36 + i]
        _axis_quat(offset_nom[r, 0] + xr[0], 2, quat[1])
        for j in range(NJ):
            pos[j + 2, 0] = a_nom[r, j] * s + xr[5 * j + 2]
            pos[j + 2, 2] = d_nom[r, j] * s + xr[5 * j + 1]
            _axis_quat(alpha_nom[r, j] + xr[5 * j + 3], 0, t1)
            _axis_quat(xr[5 * j + 4], 1, t2)
            _quat_mul(t1, t2, t3)
            if j + 1 < NJ:
                _axis_quat(offset_nom[r, j + 1] + xr[5 * (j + 1)], 2, t4)
            else:
                _axis_quat(0.0, 2, t4)
            _quat_mul(t3, t4, quat[j + 2])
        for sl in range(S):
            for k in range(NJ + 2):
                b = body_ids[r, sl, k]
                for i in range(3):
                    body_pos[b, i] = pos[k, i]
                for i in range(4):
                    body_quat[b, i] = quat[k, i]
            for i in range(3):
                site_pos[site_ids[r, sl], i] = tool[i]


@nb.njit(**JIT)
def write_payloads(masses, payload_ids, min_mass, radius, body_mass, body_inertia):
    """Payload sphere of mass max(m, min_mass) (A, S) at every replica's flange."""
    A, S = payload_ids.shape[0], payload_ids.shape[1]
    for r in range(A):
        for sl in range(S):
            m = max(masses[r, sl], min_mass)
            b = payload_ids[r, sl]
            body_mass[b] = m
            inertia = 0.4 * m * radius**2
            for i in range(3):
                body_inertia[b, i] = inertia


@nb.njit(**JIT)
def _torsion(tau, k1, k2, k3, t1, t2):
    """Torsion angle of a three-segment stiffness (K1 to T1, K2 to T2, K3 beyond), sign of tau."""
    a = abs(tau)
    if a <= t1:
        phi = a / k1
    elif a <= t2:
        phi = t1 / k1 + (a - t1) / k2
    else:
        phi = t1 / k1 + (t2 - t1) / k2 + (a - t2) / k3
    return np.sign(tau) * phi


@nb.njit(**JIT)
def write_link_angles(
    q_enc, torque, qadr, stiffness, breaks, band, compliance_on, backlash_on, qpos
):  # fmt: skip
    """qpos[qadr] = link angles: encoder angles q_enc (A, S, 6) plus the elastic deflection
    -phi(tau) (compliance: three-segment stiffness (A, 6, 3) K1..K3 with limit torques breaks
    (A, 6, 2); equal K is one constant k) and the dead-band offset -sign(tau) b / 2 (backlash),
    with tau the holding torques MuJoCo left in torque (nv,) and per-arm band (A, 6)."""
    A, S = q_enc.shape[0], q_enc.shape[1]
    for r in range(A):
        for sl in range(S):
            for j in range(NJ):
                k = qadr[r, sl, j]
                tau = torque[k]
                defl = 0.0
                if compliance_on[r]:
                    ks, ts = stiffness[r, j], breaks[r, j]
                    defl = -_torsion(tau, ks[0], ks[1], ks[2], ts[0], ts[1])
                off = -np.sign(tau) * band[r, j] / 2.0 if backlash_on[r] else 0.0
                qpos[k] = q_enc[r, sl, j] + defl + off


@nb.njit(**JIT)
def tracker_noise(
    true_points, z, u_drop, u_out, out_dir, out_mag, noise_factor, dropout, outlier_rate,
    origin, radial_um, transverse_um, growth_um_per_m, reference_m,
):  # fmt: skip
    """Tracker readings of P points (P, 3) and their validity (P,) from the draws of
    TrackerModel.measure: radial noise along the line of sight, transverse across it (both
    growing with distance, times noise_factor), gross outliers where u_out < outlier_rate,
    dropouts where u_drop < dropout (per-point rates (P,))."""
    P = true_points.shape[0]
    out = np.empty((P, 3))
    valid = np.empty(P, dtype=np.bool_)
    e_r, h, e_1, e_2 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for n in range(P):
        for i in range(3):
            e_r[i] = true_points[n, i] - origin[i]
        raw = np.sqrt(e_r[0] * e_r[0] + e_r[1] * e_r[1] + e_r[2] * e_r[2])
        dist = max(raw, 1e-9)
        for i in range(3):
            e_r[i] = e_r[i] / dist
        h[:] = 0.0
        if abs(e_r[2]) < 0.9:
            h[2] = 1.0
        else:
            h[0] = 1.0
        e_1[0] = e_r[1] * h[2] - e_r[2] * h[1]
        e_1[1] = e_r[2] * h[0] - e_r[0] * h[2]
        e_1[2] = e_r[0] * h[1] - e_r[1] * h[0]
        n1 = np.sqrt(e_1[0] * e_1[0] + e_1[1] * e_1[1] + e_1[2] * e_1[2])
        for i in range(3):
            e_1[i] = e_1[i] / n1
        e_2[0] = e_r[1] * e_1[2] - e_r[2] * e_1[1]
        e_2[1] = e_r[2] * e_1[0] - e_r[0] * e_1[2]
        e_2[2] = e_r[0] * e_1[1] - e_r[1] * e_1[0]
        extra = growth_um_per_m * (raw - reference_m)
        sr = max(radial_um + extra, 0.5 * radial_um) * 1e-6
        st = max(transverse_um + extra, 0.5 * transverse_um) * 1e-6
        d = out_dir[n]
        nd = max(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-12)
        gross = u_out[n] < outlier_rate[n]
        zr, z1, z2 = z[n, 0] * sr, z[n, 1] * st, z[n, 2] * st
        for i in range(3):
            noise = (zr * e_r[i] + z1 * e_1[i] + z2 * e_2[i]) * noise_factor[n]
            g = d[i] / nd * out_mag[n] if gross else 0.0
            out[n, i] = true_points[n, i] + noise + g
        valid[n] = u_drop[n] >= dropout[n]
    return out, valid
