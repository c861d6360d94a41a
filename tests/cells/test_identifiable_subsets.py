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
