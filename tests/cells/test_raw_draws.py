"""raw_draws makes a stream's numbers from its raw words bitwise as numpy's Generator does,
the ziggurat's rare branches included, and the fused readings kernel is the readings of
TrackerModel.draws."""

from __future__ import annotations

import copy

import numba as nb
import numpy as np
import pytest

from fleetcal.cells.raw_draws import RawWords, standard_normal, tracker_draws
from fleetcal.cells.reading_kernels import delivered_readings, drawn_readings
from fleetcal.cells.tracker import TrackerModel, TrackerSpec


@nb.njit
def _normals(words, n):
    out = np.empty(n)
    pos = 0
    for i in range(n):
        out[i], pos = standard_normal(words, pos)
    return out, pos


def test_normals_are_numpys_to_the_last_bit_rejections_included() -> None:
    """Two million normals: the wedges' rejections use extra words and the tail beyond
    the ziggurat's last layer its own loop; every value and the words used match."""
    n = 2_000_000
    words = np.random.default_rng(41).bit_generator.random_raw(n + n // 20)
    ours, used = _normals(words, n)
    ref_rng = np.random.default_rng(41)
    ref = ref_rng.standard_normal(n)
    assert np.array_equal(ours, ref)
    assert (np.abs(ref) > 3.6541528853610087).sum() > 100  # the tail branch ran
    assert used > n + 10_000  # rejections consumed words
    after = np.random.default_rng(41).bit_generator
    after.advance(used)  # numpy's generator stands where the words ran out
    assert after.random_raw() == ref_rng.bit_generator.random_raw()


@pytest.mark.parametrize("shape", [(1, 1), (1, 8), (4, 8), (3, 23)])
def test_tracker_draws_follow_the_stream_across_refills(shape) -> None:
    A, N = shape
    spec = TrackerSpec(outlier_min_mm=0.5, outlier_max_mm=5.0)
    tracker, ref = TrackerModel(spec), np.random.default_rng(7)
    words = RawWords(np.random.default_rng(7))
    for _ in range(80):
        want = tracker.draws(shape, ref)
        words.ensure(9 * A * N + 64)
        *got, pos = tracker_draws(words.words, words.pos, A, N, 0.5, 5.0)
        assert pos > 0
        words.pos = pos
        for w, g in zip(want, got, strict=True):
            assert np.array_equal(w, g)


def test_running_out_of_words_says_so() -> None:
    words = np.random.default_rng(2).bit_generator.random_raw(20)
    *_, pos = tracker_draws(words, 0, 2, 3, 0.5, 5.0)  # 54 numbers, 20 words
    assert pos == -1
    stream = RawWords(np.random.default_rng(2))
    stream.ensure(20)
    stream.pos = stream.words.shape[0] - 3
    before = stream.words[stream.pos :].copy()
    stream.refill()
    assert np.array_equal(stream.words[:3], before)  # unused words kept, in order
    assert stream.words.shape[0] - stream.pos > 64


def test_a_call_that_runs_out_draws_again_with_more() -> None:
    """RawWords.call: a kernel given too few words runs again after a refill, from the same
    position, and the position moves past exactly the words it used."""
    ref = np.random.default_rng(4)
    want = TrackerModel(TrackerSpec()).draws((2, 5), ref)
    stream = RawWords(np.random.default_rng(4))
    got = stream.call(tracker_draws, 3, 2, 5, 0.5, 5.0)  # 3 words for 90 numbers
    for w, g in zip(want, got, strict=True):
        assert np.array_equal(w, g)
    assert stream.call(tracker_draws, 1, 1, 1, 0.5, 5.0)[0][0, 0, 0] == ref.standard_normal()


def test_drawn_readings_are_delivered_readings_of_the_trackers_draws() -> None:
    rng = np.random.default_rng(5)
    A, N = 3, 6
    spec = TrackerSpec(position=(2.1, -0.3, 1.4), outlier_rate=0.2, dropout_rate=0.1)
    tracker = TrackerModel(spec)
    pts = rng.normal(0.0, 0.6, (A, N, 3))
    rest = (
        pts, rng.normal(0, 1e-5, (A, N, 3)), rng.normal(0, 1e-5, 3), rng.standard_normal((A, N, 3)),
        2e-6, True,
    )  # fmt: skip
    tail = (
        np.array([1.0, 3.0, 0.5]), np.array([0.1, 0.6, 0.3]), np.array([0.2, 0.5, 0.2]),
        tracker.origin, float(spec.radial_um), float(spec.transverse_um),
        float(spec.growth_um_per_m), float(spec.reference_distance_m), rng.random((A, N)) < 0.2,
        rng.random((A, N)) < 0.2, rng.uniform(-0.01, 0.4, (A, N)), rng.normal(size=(A, N, 6)),
        True,
    )  # fmt: skip
    stream = np.random.default_rng(9)
    draws = tracker.draws((A, N), copy.deepcopy(stream))
    want = delivered_readings(*rest, *draws, *tail)
    words = stream.bit_generator.random_raw(9 * A * N + 64)
    lo, hi = spec.outlier_min_mm, spec.outlier_max_mm
    *got, pos = drawn_readings(words, 0, float(lo), float(hi), *rest, *tail)
    assert pos > 0
    for w, g in zip(want, got, strict=True):
        assert w.dtype == g.dtype
        np.testing.assert_array_equal(g, w)
    assert got[1].any() and not got[1].all()
