"""identifiable_subsets batches the arms of one robot and pose count: every arm's matrices
and subset must be the ones it gets alone, to the last bit (the mask is in every trace)."""

from __future__ import annotations

import numpy as np
import pytest

from fleetcal.cells import identifiability
from fleetcal.cells.identifiability import (
    RANK_TOL,
    TIE_TOL,
    identifiable_subset,
    identifiable_subsets,
    stacked_jacobian,
)
from fleetcal.cells.kinematics import ArmGeometry
from fleetcal.cells.params import candidate_mask, typical_scale
from fleetcal.cells.robot import load_robot


def _alone(geom: ArmGeometry, q: np.ndarray, hayati: bool) -> tuple[np.ndarray, np.ndarray]:
    """The one-arm computation as it was before batching: R and the subset."""
    cand = np.flatnonzero(candidate_mask(geom.robot, hayati))
    J = stacked_jacobian(geom, np.zeros(39), q)[:, cand] * typical_scale()[cand]
    J = J / np.maximum(np.linalg.norm(J, axis=0), 1e-300)
    R = np.ascontiguousarray(np.linalg.qr(J, mode="r"))
    kept = identifiability._pivot_columns(R.copy(), RANK_TOL, TIE_TOL)
    return R, np.sort(cand[kept])


def _arms_and_poses(rng: np.random.Generator) -> tuple[list[ArmGeometry], list[np.ndarray]]:
    """A mixed cell: two robots, other bases, pose counts 2-30 (fewer rows than columns
    included), repeated and nearly repeated poses."""
    robots = [load_robot("ur5"), load_robot("irb120")]
    geoms, qs = [], []
    for _ in range(int(rng.integers(1, 9))):
        rb = robots[int(rng.integers(0, 2))]
        base = rng.uniform(-2.0, 2.0, 3)
        geoms.append(ArmGeometry.mounted(rb, base, (0.0, 0.0, float(rng.uniform(-180, 180)))))
        n = int(rng.choice([2, 5, 11, 11, 30]))
        q = rng.uniform(np.maximum(rb.lower, -np.pi), np.minimum(rb.upper, np.pi), (n, 6))
        if rng.random() < 0.3:
            q[n // 2 :] = q[0] + rng.normal(0.0, 1e-9, (n - n // 2, 6))
        qs.append(q)
    return geoms, qs


@pytest.mark.parametrize("hayati", [True, False])
def test_batched_subsets_equal_each_arm_alone(hayati: bool) -> None:
    rng = np.random.default_rng(11 + hayati)
    sizes = set()
    for _ in range(40):
        geoms, qs = _arms_and_poses(rng)
        got = identifiable_subsets(geoms, qs, hayati)
        for geom, q, subset in zip(geoms, qs, got, strict=True):
            np.testing.assert_array_equal(subset, _alone(geom, q, hayati)[1])
            np.testing.assert_array_equal(identifiable_subset(geom, q, hayati), subset)
            sizes.add(len(subset))
    assert len(sizes) > 3  # full rank, short pose sets and repeated poses all occurred


def test_stacked_qr_is_each_matrix_alone() -> None:
    """The batching's premise: numpy's stacked QR gives each matrix the R it gets alone."""
    rng = np.random.default_rng(3)
    rb = load_robot("ur5")
    geoms = [ArmGeometry.mounted(rb, rng.uniform(-1, 1, 3)) for _ in range(5)]
    qs = [rng.uniform(-np.pi, np.pi, (27, 6)) for _ in geoms]
    cand = np.flatnonzero(candidate_mask(rb, True))
    pairs = zip(geoms, qs, strict=True)
    Js = np.stack([stacked_jacobian(g, np.zeros(39), q)[:, cand] for g, q in pairs])
    Js = Js * typical_scale()[cand]
    Js = Js / np.maximum(np.linalg.norm(Js, axis=1, keepdims=True), 1e-300)
    R = np.linalg.qr(Js, mode="r")
    for k, (geom, q) in enumerate(zip(geoms, qs, strict=True)):
        alone = _alone(geom, q, True)[0]
        assert np.array_equal(R[k], alone) and np.array_equal(np.signbit(R[k]), np.signbit(alone))


def test_counts_must_match() -> None:
    with pytest.raises(ValueError, match="2 arms but 1 pose sets"):
        identifiable_subsets([ArmGeometry.mounted(load_robot("ur5"))] * 2, [np.zeros((3, 6))])


def _pivot_every_row(R: np.ndarray, tol: float, tie: float) -> np.ndarray:
    """The pivoting's definition, loops over every row of every column (plain Python)."""
    R = R.copy()
    m, L = R.shape
    taken, chosen, first = [False] * L, [], 0.0
    for _ in range(L):
        norms = {}
        for c in range(L):
            if not taken[c]:
                s = 0.0
                for i in range(m):
                    s += R[i, c] * R[i, c]
                norms[c] = float(np.sqrt(s))
        top = 0.0
        for v in norms.values():
            top = max(top, v)  # a NaN norm never wins
        first = top if not chosen else first
        if top <= tol * first or top == 0.0:
            break
        pick = min(c for c, v in norms.items() if v >= top * (1.0 - tie))
        taken[pick] = True
        chosen.append(pick)
        inv = 1.0 / norms[pick]
        for c in range(L):
            if taken[c]:
                continue
            for _rep in range(2):
                dot = 0.0
                for i in range(m):
                    dot += R[i, pick] * inv * R[i, c]
                for i in range(m):
                    R[i, c] -= dot * R[i, pick] * inv
    return np.array(chosen, dtype=np.int64)


def test_pivoting_skips_only_rows_that_are_zero() -> None:
    """The kernel stops its sums at the rows that can be nonzero and works four columns at a
    time: its picks are those of the loops over every row, on triangular R with dependent,
    tiny (a pivot whose inverse overflows), zero and non-finite columns, more or fewer rows
    than columns, and tolerances 0 and 1e-6."""
    rng = np.random.default_rng(11)
    for _ in range(150):
        rows, L = int(rng.integers(0, 14)), int(rng.integers(0, 13))
        J = rng.standard_normal((rows, L))
        for _ in range(int(rng.integers(0, 4))):
            a, b = rng.integers(0, max(L, 1), 2)
            if L:
                J[:, a] = J[:, b] * rng.choice([1.0, -1.0, 1e-7, 0.0])
        R = np.ascontiguousarray(np.linalg.qr(J, mode="r")) if rows and L else np.zeros((0, L))
        if R.size and rng.random() < 0.2:
            R[:, rng.integers(0, L)] *= 1e-310
        if R.size and rng.random() < 0.1:
            R[rng.integers(0, R.shape[0]), rng.integers(0, L)] = rng.choice([np.nan, np.inf])
        for tol in (RANK_TOL, 0.0):
            got = identifiability._pivot_columns(R.copy(), tol, TIE_TOL)
            with np.errstate(invalid="ignore", over="ignore"):  # the NaN and inf cases
                want = _pivot_every_row(R, tol, TIE_TOL)
            np.testing.assert_array_equal(got, want)
