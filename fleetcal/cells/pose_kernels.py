"""Compiled kernels of the pose programs: the region test of rejection sampling and the
damped least-squares IK, on the nominal model of one arm.

Why compiled: a pose library (pose_library) tests hundreds of thousands of joint draws
against its region and runs 60 IK iterations for every target and seed; as numpy over
kinematics.chain that cost hundreds of ms per arm. Here each pose is one pass of
kin_kernels' frame recursion, and the region test leaves a chain at its first failed
necessary condition.
The equations are kinematics.chain / inverse_kinematics.solve_positions's; the tests check
the kernels against them (same accept decisions, IK to 1e-12 rad).

Arm tables as kin_kernels: sign, offset, a, d, alpha (6,), tool (3,), base_pos (3,),
base_rot (3, 3) of ONE arm.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fleetcal.cells import kin_kernels
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.kin_kernels import INLINE, JIT, NJ, NP, _arm_setup, _pose


@nb.njit(**INLINE)
def _nominal_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, lc, base):
    return _arm_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, np.zeros(NP), lc, base)


@nb.njit(**INLINE)
def _box_gap(p, center, half, base_rot):
    """Distance from point p to the box center +- half (axes: base_rot's columns)."""
    g2 = 0.0
    for k in range(3):
        local = (p[0] - center[0]) * base_rot[0, k] + (p[1] - center[1]) * base_rot[1, k]
        local += (p[2] - center[2]) * base_rot[2, k]
        e = abs(local) - half[k]
        if e > 0.0:
            g2 += e * e
    return np.sqrt(g2)


@nb.njit(**JIT)
def region_mask(
    sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot,
    q, center, half, floor_margin, need,
):  # fmt: skip
    """Which rows of q (M, 6) put the tool point inside the box center +- half (in the base
    frame's axes) with frames 2..6 above the base plane - floor_margin. Stops after `need`
    accepted rows (the rest stay False); second value: how many were accepted.

    Most rows miss the box, so each row walks the chain joint by joint and stops as soon as
    a frame is below the floor or farther from the box than the rest of the chain reaches
    (both necessary conditions, the reach with a 1 um margin): same answers, half the work."""
    M = q.shape[0]
    keep = np.zeros(M, dtype=np.bool_)
    lc, base = np.empty((NJ, 6)), np.empty((4, 3))
    org, rot, p = np.empty((NJ + 1, 3)), np.empty((NJ + 1, 3, 3)), np.empty(3)
    tool = _nominal_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, lc, base)
    tool_len = np.sqrt(tool[0] ** 2 + tool[1] ** 2 + tool[2] ** 2)
    reach = np.empty(NJ + 1)  # reach[j]: farthest the tool point can be from frame j
    reach[NJ] = tool_len + 1e-6
    for j in range(NJ - 1, -1, -1):
        reach[j] = reach[j + 1] + np.sqrt(lc[j, 4] ** 2 + lc[j, 5] ** 2)
    for i in range(3):
        for k in range(3):
            rot[0, i, k] = base[i, k]
        org[0, i] = base[3, i]
    found = 0
    for n in range(M):
        if found >= need:
            break
        ok = True
        for j in range(NJ):
            th = sign[j] * q[n, j] + offset[j]
            ct, st = np.cos(th), np.sin(th)
            ca, sa, cb, sb, a, d = lc[j, 0], lc[j, 1], lc[j, 2], lc[j, 3], lc[j, 4], lc[j, 5]
            l00, l10, l20 = cb * ct - sb * sa * st, sb * sa * ct + cb * st, -sb * ca
            l01, l11, l21 = -ca * st, ca * ct, sa
            l02, l12, l22 = sb * ct + cb * sa * st, -cb * sa * ct + sb * st, cb * ca
            t0, t1 = a * ct, a * st
            for i in range(3):
                r0, r1, r2 = rot[j, i, 0], rot[j, i, 1], rot[j, i, 2]
                rot[j + 1, i, 0] = r0 * l00 + r1 * l10 + r2 * l20
                rot[j + 1, i, 1] = r0 * l01 + r1 * l11 + r2 * l21
                rot[j + 1, i, 2] = r0 * l02 + r1 * l12 + r2 * l22
                org[j + 1, i] = r0 * t0 + r1 * t1 + r2 * d + org[j, i]
            if j + 1 >= 2:
                h = (org[j + 1, 0] - base_pos[0]) * base_rot[0, 2]
                h += (org[j + 1, 1] - base_pos[1]) * base_rot[1, 2]
                h += (org[j + 1, 2] - base_pos[2]) * base_rot[2, 2]
                if not h > -floor_margin:
                    ok = False
                    break
            if j + 1 < NJ and _box_gap(org[j + 1], center, half, base_rot) > reach[j + 1]:
                ok = False
                break
        if not ok:
            continue
        for i in range(3):
            p[i] = (
                rot[NJ, i, 0] * tool[0] + rot[NJ, i, 1] * tool[1] + rot[NJ, i, 2] * tool[2]
            ) + org[NJ, i]
        for k in range(3):
            local = (p[0] - center[0]) * base_rot[0, k] + (p[1] - center[1]) * base_rot[1, k]
            local += (p[2] - center[2]) * base_rot[2, k]
            if not abs(local) <= half[k]:
                ok = False
                break
        if ok:
            keep[n] = True
            found += 1
    return keep, found


@nb.njit(**JIT)
def tool_points(sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, q):
    """Nominal tool points (M, 3) of q (M, 6)."""
    M = q.shape[0]
    out = np.empty((M, 3))
    lc, base = np.empty((NJ, 6)), np.empty((4, 3))
    org, rot, midx = np.empty((NJ + 1, 3)), np.empty((NJ + 1, 3, 3)), np.empty((NJ, 3))
    x = np.zeros(NP)
    tool = _nominal_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, lc, base)
    for n in range(M):
        _pose(sign, offset, x, q[n], lc, base, tool, org, rot, midx, out[n])
    return out


@nb.njit(**INLINE)
def _point_jacobian(sign, x, q, lc, base, tool, offset, org, rot, midx, p, J):
    """Tool point p (3,) and d p / d q J (3, 6) of one pose."""
    _pose(sign, offset, x, q, lc, base, tool, org, rot, midx, p)
    for j in range(NJ):
        z0, z1, z2 = rot[j, 0, 2], rot[j, 1, 2], rot[j, 2, 2]
        v0, v1, v2 = p[0] - org[j, 0], p[1] - org[j, 1], p[2] - org[j, 2]
        J[0, j] = (z1 * v2 - z2 * v1) * sign[j]
        J[1, j] = (z2 * v0 - z0 * v2) * sign[j]
        J[2, j] = (z0 * v1 - z1 * v0) * sign[j]


@nb.njit(**INLINE)
def _solve3(A, b):
    """Solve A y = b (3 x 3) in place by Gaussian elimination with partial pivoting."""
    for c in range(3):
        piv = c
        for r in range(c + 1, 3):
            if abs(A[r, c]) > abs(A[piv, c]):
                piv = r
        if piv != c:
            for k in range(3):
                A[c, k], A[piv, k] = A[piv, k], A[c, k]
            b[c], b[piv] = b[piv], b[c]
        for r in range(c + 1, 3):
            f = A[r, c] / A[c, c]
            for k in range(c, 3):
                A[r, k] -= f * A[c, k]
            b[r] -= f * b[c]
    for c in range(2, -1, -1):
        v = b[c]
        for k in range(c + 1, 3):
            v -= A[c, k] * b[k]
        b[c] = v / A[c, c]


@nb.njit(**JIT)
def solve_positions(
    sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot,
    lower, upper, targets, q0, iterations, damping, tol,
):  # fmt: skip
    """Damped least-squares IK of targets (N, 3) from q0 (N, 6): every target steps together
    until all are within tol (as inverse_kinematics.solve_positions). Returns q (N, 6) and
    the final position errors (N,)."""
    N = targets.shape[0]
    q = np.empty((N, NJ))
    for n in range(N):
        for j in range(NJ):
            q[n, j] = min(max(q0[n, j], lower[j]), upper[j])
    lc, base = np.empty((NJ, 6)), np.empty((4, 3))
    org, rot, midx = np.empty((NJ + 1, 3)), np.empty((NJ + 1, 3, 3)), np.empty((NJ, 3))
    x = np.zeros(NP)
    tool = _nominal_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, lc, base)
    J = np.empty((N, 3, NJ))
    err = np.empty((N, 3))
    p = np.empty(3)
    A, y = np.empty((3, 3)), np.empty(3)
    damp2 = damping * damping
    for _ in range(iterations):
        done = True
        for n in range(N):
            _point_jacobian(sign, x, q[n], lc, base, tool, offset, org, rot, midx, p, J[n])
            for i in range(3):
                err[n, i] = targets[n, i] - p[i]
            if not np.sqrt(err[n, 0] ** 2 + err[n, 1] ** 2 + err[n, 2] ** 2) < tol:
                done = False
        if done:
            break
        for n in range(N):
            Jn = J[n]
            for i in range(3):
                for k in range(3):
                    s = 0.0
                    for j in range(NJ):
                        s += Jn[i, j] * Jn[k, j]
                    A[i, k] = s + (damp2 if i == k else 0.0)
                y[i] = err[n, i]
            _solve3(A, y)
            step2 = 0.0
            dq = np.empty(NJ)
            for j in range(NJ):
                dq[j] = Jn[0, j] * y[0] + Jn[1, j] * y[1] + Jn[2, j] * y[2]
                step2 += dq[j] * dq[j]
            scale = min(1.0, 0.5 / max(np.sqrt(step2), 1e-12))
            for j in range(NJ):
                q[n, j] = min(max(q[n, j] + dq[j] * scale, lower[j]), upper[j])
    res = np.empty(N)
    for n in range(N):
        _pose(sign, offset, x, q[n], lc, base, tool, org, rot, midx, p)
        res[n] = np.sqrt(
            (targets[n, 0] - p[0]) ** 2 + (targets[n, 1] - p[1]) ** 2 + (targets[n, 2] - p[2]) ** 2
        )
    return q, res


def arm_table(geom) -> tuple[np.ndarray, ...]:
    """The kernels' arm tables of one ArmGeometry (C-contiguous float64)."""
    rb = geom.robot
    return tuple(
        np.ascontiguousarray(v, dtype=np.float64)
        for v in (
            rb.sign, rb.offset, rb.a, rb.d, rb.alpha, rb.tool_point,
            geom.base_position, geom.base_rotation,
        )
    )  # fmt: skip


@nb.njit(**JIT)
def gather_cyclic(table, lengths, k, n, q):
    """Iteration k's n poses of every arm's cyclic list (cell_sim: the (A, L, 6) table and
    its lengths (A,)) written into q[:, :n]: pose (k n + i) mod length, in one call instead
    of numpy's index arithmetic and fancy gather."""
    for a in range(table.shape[0]):
        for i in range(n):
            row = (k * n + i) % lengths[a]
            for j in range(table.shape[2]):
                q[a, i, j] = table[a, row, j]


# Kernels here use kernels or constants of these modules: an edit there recompiles them
# (kernel_cache).
depends_on(globals(), kin_kernels)
