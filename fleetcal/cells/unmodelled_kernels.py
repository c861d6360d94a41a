"""Compiled kernels of the unmodelled truth effects (they run on every twin call).

IEEE arithmetic (no fastmath), as twin_kernels: the same inputs always give the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

JIT = {"cache": True, "nogil": True, "fastmath": False}
NJ = 6


@nb.njit(**JIT)
def transmission_offsets(q, orders, amplitude, phase, enabled):
    """Angle error (A, S, 6) at joint angles q (A, S, 6): sum_h a_h sin(n_h q + phi_h) with
    per-arm amplitude, phase (A, 6, H), orders (H,); zero where enabled[a] is false."""
    A, S = q.shape[0], q.shape[1]
    H = orders.shape[0]
    out = np.zeros((A, S, NJ))
    for r in range(A):
        if not enabled[r]:
            continue
        for s in range(S):
            for j in range(NJ):
                acc = 0.0
                for h in range(H):
                    acc += amplitude[r, j, h] * np.sin(orders[h] * q[r, s, j] + phase[r, j, h])
                out[r, s, j] = acc
    return out


@nb.njit(**JIT)
def _add_transmission(q, out, r, s, orders, amplitude, phase):
    """out[r, s] = q[r, s] + transmission_offsets' sum there, in its order."""
    for j in range(NJ):
        acc = 0.0
        for h in range(orders.shape[0]):
            acc += amplitude[r, j, h] * np.sin(orders[h] * q[r, s, j] + phase[r, j, h])
        out[r, s, j] = q[r, s, j] + acc


@nb.njit(**JIT)
def encoder_angles(
    q_cmd, fault, n_fresh, tail_q, tail_out, known, orders, amplitude, phase, enabled
):  # fmt: skip
    """What the twin's encoders read, (A, S, 6): q_cmd (A, S, 6) + fault (A, 6) + the
    reducers' transmission error there (transmission_offsets; + 0.0 on a disabled arm), as
    numpy's q_enc + transmission_offsets(q_enc) gives it. The slots from n_fresh on hold the
    validation poses, the same every iteration until a fault moves them: where their angles
    equal tail_q (A, S - n_fresh, 6) bit for bit (and known: the buffers hold a tail) they
    take tail_out, else both are refilled. Returns the angles and whether the tail was reused."""
    A, S = q_cmd.shape[0], q_cmd.shape[1]
    q = np.empty((A, S, NJ))
    for r in range(A):
        for s in range(S):
            for j in range(NJ):
                q[r, s, j] = q_cmd[r, s, j] + fault[r, j]
    out = np.empty((A, S, NJ))
    tail = q[:, n_fresh:].copy()
    reused = known and (tail.view(np.int64) == tail_q.view(np.int64)).all()
    for r in range(A):
        for s in range(S):
            if s >= n_fresh and reused:
                for j in range(NJ):
                    out[r, s, j] = tail_out[r, s - n_fresh, j]
            elif enabled[r]:
                _add_transmission(q, out, r, s, orders, amplitude, phase)
            else:
                for j in range(NJ):
                    out[r, s, j] = q[r, s, j] + 0.0
    if not reused:
        tail_q[:] = tail
        tail_out[:] = out[:, n_fresh:]
    return out, reused


@nb.njit(**JIT)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@nb.njit(**JIT)
def _perp(v, u, out):
    d = v[0] * u[0] + v[1] * u[1] + v[2] * u[2]
    for i in range(3):
        out[i] = v[i] - d * u[i]


@nb.njit(**JIT)
def bending_shift(body_mass, xipos, xpos, site_xpos, ids, site_ids, ei, scale, gravity):
    """Tool displacement (A, S, 3) from the cantilever bending of every link with finite ei
    (A, 6): ids (A, S, 8) are link1..6, flange, payload bodies. Link j spans link j's origin
    to the next body's; the distal weight F (tip), its moment M about the tip and the link's
    own weight w per length give tip displacement F L^3/3EI + (M x u) L^2/2EI + w L^4/8EI and
    rotation (u x F) L^2/2EI + M L/EI + (u x w) L^3/6EI (perpendicular parts), applied to the
    tool point."""
    A, S = ids.shape[0], ids.shape[1]
    out = np.zeros((A, S, 3))
    work = np.empty((15, 3))
    u, span, f, m, w, c = work[0], work[1], work[2], work[3], work[4], work[5]
    fp, mp, wp, t1, t2, t3, arm, turn, move = (
        work[6], work[7], work[8], work[9], work[10], work[11], work[12], work[13], work[14]
    )  # fmt: skip
    for r in range(A):
        if scale[r] <= 0.0:
            continue
        for s in range(S):
            tool = site_xpos[site_ids[r, s]]
            for j in range(NJ):
                if not np.isfinite(ei[r, j]):
                    continue
                k = scale[r] / ei[r, j]
                p0, p1 = xpos[ids[r, s, j]], xpos[ids[r, s, j + 1]]
                for i in range(3):
                    span[i] = p1[i] - p0[i]
                length = max(np.sqrt(span[0] ** 2 + span[1] ** 2 + span[2] ** 2), 1e-9)
                for i in range(3):
                    u[i] = span[i] / length
                md = 0.0
                c[:] = 0.0
                for b in range(j + 1, NJ + 2):
                    mb = body_mass[ids[r, s, b]]
                    md += mb
                    for i in range(3):
                        c[i] += mb * xipos[ids[r, s, b], i]
                for i in range(3):
                    c[i] = c[i] / max(md, 1e-12) - p1[i]
                    f[i] = md * gravity[i]
                    w[i] = body_mass[ids[r, s, j]] * gravity[i] / length
                _cross(c, f, m)
                _perp(f, u, fp)
                _perp(m, u, mp)
                _perp(w, u, wp)
                _cross(u, fp, t1)
                _cross(u, wp, t2)
                _cross(mp, u, t3)
                L2, L3 = length * length, length * length * length
                for i in range(3):
                    turn[i] = (t1[i] * L2 / 2 + mp[i] * length + t2[i] * L3 / 6) * k
                    move[i] = (fp[i] * L3 / 3 + t3[i] * L2 / 2 + wp[i] * L3 * length / 8) * k
                    arm[i] = tool[i] - p1[i]
                _cross(turn, arm, t1)
                for i in range(3):
                    out[r, s, i] += move[i] + t1[i]
    return out
