"""One compiled pass from an iteration's true tool points to its delivered readings.

Why: between the twin's positions and the batches a calibrator gets, a step ran some thirty
small numpy calls (scatter, vibration, the tracker's registration and seating, the per-point
rates, the tracker's noise, the delivery flags, the compaction), each costing more than its
arithmetic. Two kernels do the same element-wise operations in the same order, so every
reading is bitwise what those calls gave. The registration's small rotation stays a numpy
matmul between the two: it runs through BLAS (fused multiply-adds), which a compiled loop
would not reproduce bit for bit. tests/cells/test_reading_kernels.py checks the bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from fleetcal.cells import mdp_kernels, raw_draws, twin_kernels
from fleetcal.cells.kernel_cache import depends_on
from fleetcal.cells.mdp_kernels import compact_readings, delivery
from fleetcal.cells.raw_draws import tracker_draws
from fleetcal.cells.twin_kernels import tracker_noise

JIT = {"cache": True, "nogil": True, "fastmath": False}


@nb.njit(**JIT)
def seen_points(truth, n_meas, normals, sigma, vibration, origin):
    """The reflector points of the measured slots (A, N, 3): true point + repeatability
    scatter (normals[0] x sigma (A,)) + vibration (normals[1] x amplitude (A,)); and their
    offsets from the tracker head origin (3,), which the registration rotates."""
    A = truth.shape[0]
    pts = np.empty((A, n_meas, 3))
    rel = np.empty((A, n_meas, 3))
    for a in range(A):
        for n in range(n_meas):
            for i in range(3):
                p = (
                    truth[a, n, i]
                    + normals[0, a, n, i] * sigma[a]
                    + normals[1, a, n, i] * (vibration[a])
                )
                pts[a, n, i] = p
                rel[a, n, i] = p - origin[i]
    return pts, rel


@nb.njit(**JIT)
def delivered_readings(
    pts, rotated, shift, seat, seating_sigma, registered, z, u, out_dir, out_mag,
    noise_factor, dropout, outlier_rate, origin, radial_um, transverse_um, growth_um_per_m,
    reference_m, collides, occluded, clearance, q, compact,
):  # fmt: skip
    """What the tracker delivers of the points pts (A, N, 3): registered (pts + rotated +
    shift (3,) + seat x seating_sigma, TrackerRegistration.apply) unless `registered` is
    off, then twin_kernels.tracker_noise with the draws of TrackerModel.draws and per-arm
    noise factor and extra dropout and outlier rates (A,), then mdp_kernels.delivery with
    the workspace flags (A, N) and, if `compact`, mdp_kernels.compact_readings of q."""
    A, N = pts.shape[0], pts.shape[1]
    seen = np.empty((A, N, 3))
    for a in range(A):
        for n in range(N):
            for i in range(3):
                if registered:
                    v = pts[a, n, i] + rotated[a, n, i]
                    v = v + shift[i]
                    seen[a, n, i] = v + seat[a, n, i] * seating_sigma
                else:
                    seen[a, n, i] = pts[a, n, i]
    P = A * N
    nf, dr, orate = np.empty(P), np.empty(P), np.empty(P)
    for a in range(A):
        for n in range(N):
            nf[a * N + n] = noise_factor[a]
            dr[a * N + n] = dropout[a]
            orate[a * N + n] = outlier_rate[a]
    flat, valid_flat = tracker_noise(
        seen.reshape(P, 3), z.reshape(P, 3), u[0].reshape(P), u[1].reshape(P),
        out_dir.reshape(P, 3), out_mag.reshape(P), nf, dr, orate, origin, radial_um,
        transverse_um, growth_um_per_m, reference_m,
    )  # fmt: skip
    points = flat.reshape(A, N, 3)
    valid = valid_flat.reshape(A, N)
    delivered, skipped, lost_occ, lost_trk, clear_min = delivery(
        valid, collides, occluded, clearance
    )
    if compact:
        qc, pc, w, counts = compact_readings(q, points, delivered)
    else:
        qc, pc = np.zeros((A, 0, q.shape[2])), np.zeros((A, 0, 3))
        w, counts = np.zeros((A, 0)), np.zeros(A, dtype=np.int64)
    return points, delivered, skipped, lost_occ, lost_trk, clear_min, qc, pc, w, counts


@nb.njit(**JIT)
def drawn_readings(
    words, pos, low_mm, high_mm, pts, rotated, shift, seat, seating_sigma, registered,
    noise_factor, dropout, outlier_rate, origin, radial_um, transverse_um, growth_um_per_m,
    reference_m, collides, occluded, clearance, q, compact,
):  # fmt: skip
    """delivered_readings with the tracker's draws made from its stream's raw words at pos
    (raw_draws.tracker_draws, outlier magnitudes in [low_mm, high_mm)): its ten outputs,
    then the words' next position (-1: they ran out; call again with more)."""
    A, N = pts.shape[0], pts.shape[1]
    z, u, out_dir, out_mag, pos = tracker_draws(words, pos, A, N, low_mm, high_mm)
    out = delivered_readings(
        pts, rotated, shift, seat, seating_sigma, registered, z, u, out_dir, out_mag,
        noise_factor, dropout, outlier_rate, origin, radial_um, transverse_um, growth_um_per_m,
        reference_m, collides, occluded, clearance, q, compact,
    )  # fmt: skip
    return (*out, pos)


# Kernels here use kernels or constants of these modules: an edit there recompiles them
# (kernel_cache).
depends_on(globals(), mdp_kernels, raw_draws, twin_kernels)
