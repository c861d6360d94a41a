"""Compiled kernels of the stacked estimator kinematics (arm_stack): frames, identification
Jacobian and the damped Gauss-Newton normal equations of every agent of a cell.

Why compiled: a cell step evaluates a few hundred tiny 6-joint chains; as numpy on
(A, N, 6, 4, 4) arrays it spent most of its time in per-call overhead and temporaries. Here
one pass per pose builds its 7 frames and, where needed, its 3 x 39 Jacobian rows, and the
fused kernel accumulates J^T J and J^T r directly (the Jacobian is never stored). The equations
are kinematics.chain / identification_jacobian's, checked against them to 1e-12 in the tests.
IEEE arithmetic (no fastmath), so the same inputs always give the same bits.

Arm tables (A, 6): sign, offset, a, d, alpha; tool (A, 3); base_pos (A, 3); base_rot (A, 3, 3).
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
INLINE = {**JIT, "inline": "always"}  # helpers: no call or refcount cost per pose
NJ = 6
NP = 39


@nb.njit(**INLINE)
def _arm_setup(a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, x, lc, base):
    """Per-arm constants: lc (6, 6) = ca, sa, cb, sb, a, d per joint; base (4, 3) = rotation
    rows 0-2 and translation; returns the tool vector (3,) in the flange frame."""
    for j in range(NJ):
        al = alpha_nom[j] + x[5 * j + 3]
        be = x[5 * j + 4]
        lc[j, 0] = np.cos(al)
        lc[j, 1] = np.sin(al)
        lc[j, 2] = np.cos(be)
        lc[j, 3] = np.sin(be)
        lc[j, 4] = a_nom[j] + x[5 * j + 2]
        lc[j, 5] = d_nom[j] + x[5 * j + 1]
    cx, cy, cz = np.cos(x[33]), np.cos(x[34]), np.cos(x[35])
    sx, sy, sz = np.sin(x[33]), np.sin(x[34]), np.sin(x[35])
    rpy = np.empty((3, 3))
    rpy[0, 0], rpy[0, 1], rpy[0, 2] = cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx
    rpy[1, 0], rpy[1, 1], rpy[1, 2] = sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx
    rpy[2, 0], rpy[2, 1], rpy[2, 2] = -sy, cy * sx, cy * cx
    for i in range(3):
        for k in range(3):
            base[i, k] = rpy[i, 0] * base_rot[0, k] + rpy[i, 1] * base_rot[1, k]
            base[i, k] += rpy[i, 2] * base_rot[2, k]
        base[3, i] = base_pos[i] + x[30 + i]
    tool = np.empty(3)
    for i in range(3):
        tool[i] = tool_nom[i] + x[36 + i]
    return tool


@nb.njit(**INLINE)
def _pose(sign, offset, x, q, lc, base, tool, org, rot, midx, point):
    """Frames of one pose: org (7, 3), rot (7, 3, 3), midx (6, 3) (x axis after Rz(theta)),
    tool point (3,). Frame 0 is the base, frame j the one after joint j."""
    for i in range(3):
        for k in range(3):
            rot[0, i, k] = base[i, k]
        org[0, i] = base[3, i]
    for j in range(NJ):
        th = sign[j] * q[j] + offset[j] + x[5 * j]
        ct, st = np.cos(th), np.sin(th)
        ca, sa, cb, sb, a, d = lc[j, 0], lc[j, 1], lc[j, 2], lc[j, 3], lc[j, 4], lc[j, 5]
        # Rz(theta) Rx(alpha) Ry(beta), columns: new_x = cb col_x - sb col_z, col_y, new_z.
        l00, l10, l20 = cb * ct - sb * sa * st, sb * sa * ct + cb * st, -sb * ca
        l01, l11, l21 = -ca * st, ca * ct, sa
        l02, l12, l22 = sb * ct + cb * sa * st, -cb * sa * ct + sb * st, cb * ca
        t0, t1 = a * ct, a * st
        for i in range(3):
            r0, r1, r2 = rot[j, i, 0], rot[j, i, 1], rot[j, i, 2]
            midx[j, i] = r0 * ct + r1 * st
            rot[j + 1, i, 0] = r0 * l00 + r1 * l10 + r2 * l20
            rot[j + 1, i, 1] = r0 * l01 + r1 * l11 + r2 * l21
            rot[j + 1, i, 2] = r0 * l02 + r1 * l12 + r2 * l22
            org[j + 1, i] = r0 * t0 + r1 * t1 + r2 * d + org[j, i]
    for i in range(3):
        point[i] = (
            rot[NJ, i, 0] * tool[0] + rot[NJ, i, 1] * tool[1] + rot[NJ, i, 2] * tool[2]
        ) + org[NJ, i]


@nb.njit(**INLINE)
def _cross_col(u0, u1, u2, v0, v1, v2, out, col):
    """out[:, col] = u x v."""
    out[0, col] = u1 * v2 - u2 * v1
    out[1, col] = u2 * v0 - u0 * v2
    out[2, col] = u0 * v1 - u1 * v0


@nb.njit(**INLINE)
def _jacobian_rows(org, rot, midx, point, x, J):
    """d(tool point)/dx of one pose, J (3, 39): screw axes of each elementary motion."""
    _joint_columns(org, rot, midx, point, J)
    p0, p1, p2 = point[0], point[1], point[2]
    d0, d1, d2 = p0 - org[0, 0], p1 - org[0, 1], p2 - org[0, 2]
    # R = Rz Ry Rx: rx turns about Rz Ry e_x, ry about Rz e_y, rz about world z.
    cy, sy, cz, sz = np.cos(x[34]), np.sin(x[34]), np.cos(x[35]), np.sin(x[35])
    _cross_col(cz * cy, sz * cy, -sy, d0, d1, d2, J, 33)
    _cross_col(-sz, cz, 0.0, d0, d1, d2, J, 34)
    _cross_col(0.0, 0.0, 1.0, d0, d1, d2, J, 35)


@nb.njit(**INLINE)
def _joint_columns(org, rot, midx, point, J):
    """Every column of one pose's J (3, 39) but the base rotation's (33-35)."""
    p0, p1, p2 = point[0], point[1], point[2]
    for j in range(NJ):
        k = 5 * j
        z0, z1, z2 = rot[j, 0, 2], rot[j, 1, 2], rot[j, 2, 2]
        _cross_col(z0, z1, z2, p0 - org[j, 0], p1 - org[j, 1], p2 - org[j, 2], J, k)  # dtheta
        m0, m1, m2 = midx[j, 0], midx[j, 1], midx[j, 2]
        J[0, k + 1], J[1, k + 1], J[2, k + 1] = z0, z1, z2  # dd: z_{j-1}
        J[0, k + 2], J[1, k + 2], J[2, k + 2] = m0, m1, m2  # da: x_mid
        d0, d1, d2 = p0 - org[j + 1, 0], p1 - org[j + 1, 1], p2 - org[j + 1, 2]
        _cross_col(m0, m1, m2, d0, d1, d2, J, k + 3)  # dalpha: x_mid x (p - o_j)
        y0, y1, y2 = rot[j + 1, 0, 1], rot[j + 1, 1, 1], rot[j + 1, 2, 1]
        _cross_col(y0, y1, y2, d0, d1, d2, J, k + 4)  # dbeta: y_j x (p - o_j)
    for i in range(3):
        for c in range(3):
            J[i, 30 + c] = 1.0 if i == c else 0.0
            J[i, 36 + c] = rot[NJ, i, c]


@nb.njit(**JIT)
def chain_joint_columns(origins, rotations, mid_x, point, J):
    """kinematics.chain_jacobian's columns but the base rotation's, from a chain's frames
    (origins (R, N, 7, 3), rotations (R, N, 7, 3, 3), mid_x (R, N, 6, 3), point (R, N, 3))
    into J (R, N, 3, 39). The same products and differences as numpy's cross, in the same
    order: the same bits as the numpy loop it replaces (tests/cells/test_chain_jacobian.py)."""
    for r in range(point.shape[0]):
        for n in range(point.shape[1]):
            _joint_columns(origins[r, n], rotations[r, n], mid_x[r, n], point[r, n], J[r, n])


@nb.njit(**JIT)
def frames(sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, x, q):
    """Every frame of every arm and pose: origins (A, N, 7, 3), rotations (A, N, 7, 3, 3),
    mid_x (A, N, 6, 3), points (A, N, 3)."""
    A, N = q.shape[0], q.shape[1]
    org = np.empty((A, N, NJ + 1, 3))
    rot = np.empty((A, N, NJ + 1, 3, 3))
    midx = np.empty((A, N, NJ, 3))
    pts = np.empty((A, N, 3))
    lc = np.empty((NJ, 6))
    base = np.empty((4, 3))
    for r in range(A):
        tool = _arm_setup(
            a_nom[r], d_nom[r], alpha_nom[r], tool_nom[r], base_pos[r], base_rot[r], x[r], lc, base
        )
        for n in range(N):
            _pose(
                sign[r], offset[r], x[r], q[r, n], lc, base, tool, org[r, n], rot[r, n],
                midx[r, n], pts[r, n],
            )  # fmt: skip
    return org, rot, midx, pts


@nb.njit(**JIT)
def jacobian(sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot, x, q, skip, live):
    """Identification Jacobian (A, N - skip, 3, 39) of q[:, skip:] and points (A, N, 3), at
    the poses where live (A, N) is set; zeros (J rows and point) elsewhere: a re-solve
    window's padding carries zero weight, so its rows only ever multiply zeros."""
    A, N = q.shape[0], q.shape[1]
    J = np.empty((A, N - skip, 3, NP))  # (np.zeros would take fresh pages: slower)
    pts = np.empty((A, N, 3))
    org, rot, midx = np.empty((NJ + 1, 3)), np.empty((NJ + 1, 3, 3)), np.empty((NJ, 3))
    lc, base = np.empty((NJ, 6)), np.empty((4, 3))
    for r in range(A):
        tool = _arm_setup(
            a_nom[r], d_nom[r], alpha_nom[r], tool_nom[r], base_pos[r], base_rot[r], x[r], lc, base
        )
        for n in range(N):
            if not live[r, n]:
                pts[r, n] = 0.0
                if n >= skip:
                    J[r, n - skip] = 0.0
                continue
            _pose(sign[r], offset[r], x[r], q[r, n], lc, base, tool, org, rot, midx, pts[r, n])
            if n >= skip:
                _jacobian_rows(org, rot, midx, pts[r, n], x[r], J[r, n - skip])
    return J, pts


@nb.njit(**INLINE)
def _cholesky_solve(H, g, n):
    """Solve H s = g in place (g becomes s) for the SPD leading n x n block of H."""
    for j in range(n):
        v = H[j, j]
        for k in range(j):
            v -= H[j, k] * H[j, k]
        d = np.sqrt(v)
        H[j, j] = d
        for i in range(j + 1, n):
            v = H[i, j]
            for k in range(j):
                v -= H[i, k] * H[j, k]
            H[i, j] = v / d
    for i in range(n):
        v = g[i]
        for k in range(i):
            v -= H[i, k] * g[k]
        g[i] = v / H[i, i]
    for i in range(n - 1, -1, -1):
        v = g[i]
        for k in range(i + 1, n):
            v -= H[k, i] * g[k]
        g[i] = v / H[i, i]


@nb.njit(**JIT)
def gauss_newton(
    sign, offset, a_nom, d_nom, alpha_nom, tool_nom, base_pos, base_rot,
    x, q, points, weight, mask, diag, val_q,
):  # fmt: skip
    """Per agent: damped GN step (A, 39) of the weighted residuals of (q, points) (A, M, ...)
    on the masked columns (the others get a zero step), residual sum of squares (A,), number
    of weighted points (A,), and the tool points (A, V, 3) at val_q (A, V, 6)."""
    A, M, V = q.shape[0], q.shape[1], val_q.shape[1]
    step = np.zeros((A, NP))
    sq = np.zeros(A)
    count = np.zeros(A)
    val = np.empty((A, V, 3))
    org, rot, midx = np.empty((NJ + 1, 3)), np.empty((NJ + 1, 3, 3)), np.empty((NJ, 3))
    lc, base = np.empty((NJ, 6)), np.empty((4, 3))
    J, Jc = np.empty((3, NP)), np.empty((3, NP))
    H, g = np.empty((NP, NP)), np.empty(NP)
    idx = np.empty(NP, dtype=np.int64)
    p, res = np.empty(3), np.empty(3)
    for r in range(A):
        tool = _arm_setup(
            a_nom[r], d_nom[r], alpha_nom[r], tool_nom[r], base_pos[r], base_rot[r], x[r], lc, base
        )
        for n in range(V):
            _pose(sign[r], offset[r], x[r], val_q[r, n], lc, base, tool, org, rot, midx, val[r, n])
        P = 0
        for c in range(NP):
            if mask[r, c]:
                idx[P] = c
                P += 1
        H[:P, :P] = 0.0
        g[:P] = 0.0
        for n in range(M):
            w = weight[r, n]
            if w == 0.0:
                continue
            count[r] += w
            _pose(sign[r], offset[r], x[r], q[r, n], lc, base, tool, org, rot, midx, p)
            _jacobian_rows(org, rot, midx, p, x[r], J)
            for i in range(3):
                res[i] = (points[r, n, i] - p[i]) * w
                sq[r] += res[i] * res[i]
                for c in range(P):
                    Jc[i, c] = J[i, idx[c]] * w
            j0, j1, j2 = Jc[0], Jc[1], Jc[2]
            for c in range(P):
                a0, a1, a2 = j0[c], j1[c], j2[c]
                g[c] += a0 * res[0] + a1 * res[1] + a2 * res[2]
                h = H[c]
                for e in range(c + 1):  # lower triangle, rank-3 update
                    h[e] += a0 * j0[e] + a1 * j1[e] + a2 * j2[e]
        if count[r] == 0.0:
            continue
        for c in range(P):
            H[c, c] += diag[r, idx[c]]
        _cholesky_solve(H, g, P)
        for c in range(P):
            step[r, idx[c]] = g[c]
    return step, sq, count, val
