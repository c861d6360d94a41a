"""The compiled reading pass gives bitwise the readings of the calls it replaced: scatter and
vibration, TrackerRegistration.apply, TrackerModel.measure, delivery and compaction."""

import copy

import numpy as np
import pytest

from fleetcal.cells.mdp_kernels import compact_readings, delivery
from fleetcal.cells.reading_kernels import delivered_readings, seen_points
from fleetcal.cells.tracker import TrackerModel, TrackerSpec
from fleetcal.cells.unmodelled import TrackerRegistration


def _case(seed: int, registered: bool):
    rng = np.random.default_rng(seed)
    A, S, N = 3, 7, 5
    spec = TrackerSpec(position=(2.1, -0.3, 1.4), outlier_rate=0.2, dropout_rate=0.1)
    reg = TrackerRegistration(5e-6, 2e-6, 11.5e-6, 1.5e-6, enabled=registered)
    reg.step(3600.0, rng.standard_normal(6) * 50)  # a visible drift and rotation
    return dict(
        truth=rng.normal(0.0, 0.6, (A, S, 3)),
        q=rng.normal(size=(A, S, 6)),
        sigma=rng.uniform(1e-5, 3e-5, A),
        vibration=np.array([0.0, 4e-5, 1e-6]),
        noise_factor=np.array([1.0, 3.0, 0.5]),
        extra_dropout=np.array([0.0, 0.5, 0.2]),
        extra_outlier=np.array([0.0, 0.3, 0.0]),
        collides=rng.random((A, N)) < 0.2,
        occluded=rng.random((A, N)) < 0.2,
        clearance=rng.uniform(-0.01, 0.4, (A, N)),
        tracker=TrackerModel(spec),
        reg=reg,
        ambient=1.7,
        draws=np.random.default_rng(seed + 100),
        N=N,
    )


def _reference(c):
    """The calls CellSimulation.step made before the compiled pass."""
    rng, N = copy.deepcopy(c["draws"]), c["N"]
    A = c["truth"].shape[0]
    normals = rng.standard_normal((2, A, N, 3))
    seat = rng.standard_normal((A, N, 3))
    scatter = normals[0] * c["sigma"][:, None, None]
    vib = normals[1] * c["vibration"][:, None, None]
    origin = np.asarray(c["tracker"].spec.position, float)
    seen = c["reg"].apply(c["truth"][:, :N] + scatter + vib, origin, c["ambient"], seat)
    reading = c["tracker"].measure(
        seen,
        rng,
        noise_factor=c["noise_factor"][:, None],
        extra_dropout=c["extra_dropout"][:, None],
        extra_outlier_rate=c["extra_outlier"][:, None],
    )
    flags = delivery(reading.valid, c["collides"], c["occluded"], c["clearance"])
    packed = compact_readings(c["q"][:, :N], reading.points, flags[0])
    return (reading.points, *flags, *packed)


def _compiled(c, compact=True):
    rng, N = copy.deepcopy(c["draws"]), c["N"]
    A = c["truth"].shape[0]
    normals = rng.standard_normal((2, A, N, 3))
    seat = rng.standard_normal((A, N, 3))
    tr, reg = c["tracker"], c["reg"]
    pts, rel = seen_points(c["truth"], N, normals, c["sigma"], c["vibration"], tr.origin)
    skew, shift = reg.rotation_and_shift(tr.origin, c["ambient"])
    z, u, out_dir, out_mag = tr.draws((A, N), rng)
    s = tr.spec
    return delivered_readings(
        pts, rel @ skew.T, shift, seat, reg.seating_sigma_m, reg.enabled, z, u, out_dir,
        out_mag, c["noise_factor"], s.dropout_rate + c["extra_dropout"],
        s.outlier_rate + c["extra_outlier"], tr.origin, float(s.radial_um),
        float(s.transverse_um), float(s.growth_um_per_m), float(s.reference_distance_m),
        c["collides"], c["occluded"], c["clearance"], c["q"][:, :N], compact,
    )  # fmt: skip


@pytest.mark.parametrize("registered", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_compiled_readings_are_the_calls_bit_for_bit(seed, registered):
    c = _case(seed, registered)
    want, got = _reference(c), _compiled(c)
    assert len(want) == len(got)
    for w, g in zip(want, got, strict=True):
        assert w.dtype == g.dtype
        np.testing.assert_array_equal(g, w)
    assert got[1].any() and not got[1].all()  # some readings delivered, some not
    assert (got[4] > 0).any()  # the tracker lost some (dropouts)


def test_uncompacted_pass_keeps_the_points_and_flags():
    c = _case(3, True)
    full, bare = _compiled(c), _compiled(c, compact=False)
    for w, g in zip(full[:6], bare[:6], strict=True):
        np.testing.assert_array_equal(g, w)
    assert bare[6].shape[1] == 0 and bare[9].sum() == 0
