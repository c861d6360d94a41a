"""CUSUM and EWMA on hand-worked numbers, ARL design, and the trigger engine."""

import math

import numpy as np
import pytest

from fleetcal.fleet import detector as d


def test_cusum_hand_worked():
    c = d.Cusum(k=0.5, h=4.0)
    # S_t = max(0, S_{t-1} + z_t - 0.5)
    expect = [0.0, 0.5, 2.0, 3.0, 1.5, 4.0, 4.1]
    alarms = [c.update(z) for z in [0.0, 1.0, 2.0, 1.5, -1.0, 3.0, 0.6]]
    assert alarms == [False] * 6 + [True]  # 4.0 is not above h; 4.1 is
    c2 = d.Cusum(0.5, 4.0)
    got = []
    for z in [0.0, 1.0, 2.0, 1.5, -1.0, 3.0, 0.6]:
        c2.update(z)
        got.append(c2.s)
    assert got == pytest.approx(expect)


def test_ewma_hand_worked():
    e = d.Ewma(lam=0.2, L=3.0)
    # E_t = max(0, 0.8 E_{t-1} + 0.2 z_t): 0.2, 0.56, max(0, 0.448-0.6)=0, 0.1
    got = []
    for z in [1.0, 2.0, -3.0, 0.5]:
        e.update(z)
        got.append(e.e)
    assert got == pytest.approx([0.2, 0.56, 0.0, 0.1])
    assert e.limit == pytest.approx(3.0 * math.sqrt(0.2 / 1.8))  # = 1.0
    assert e.update(6.0)  # 0.08 + 1.2 = 1.28 > 1.0


def test_siegmund_hand_worked_and_markov_agree():
    # k=0.5, h=4: b = 5.166, ARL = (e^b - b - 1) / (2 * 0.25) = 338.1
    b = 4 + 1.166
    assert d.siegmund_arl(0.5, 4.0) == pytest.approx((math.exp(b) - b - 1) / 0.5)
    assert d.siegmund_arl(0.5, 4.0) == pytest.approx(338.1, abs=0.1)
    assert d.cusum_arl_markov(0.5, 4.0) == pytest.approx(336, rel=0.01)  # literature ~336
    for shift in (0.0, 1.0, 2.0):
        assert d.cusum_arl_markov(0.5, 5.0, shift) == pytest.approx(
            d.siegmund_arl(0.5, 5.0, shift), rel=0.05
        )


def test_fleet_budget_design():
    arl0 = d.fleet_arl0(1000, 1.0, 8 * 3600, 1.0)
    assert arl0 == 2.88e7
    lim = d.ChartLimits.for_arl(arl0)
    assert d.siegmund_arl(lim.k, lim.h) == pytest.approx(arl0, rel=1e-6)
    assert 15.0 < lim.h < 15.6
    assert d.ewma_arl_markov(lim.lam, lim.L, m=150) == pytest.approx(arl0, rel=0.01)
    # still quick on a real shift: 2 sigma detected in ~11 samples
    assert d.siegmund_arl(lim.k, lim.h, 2.0) < 12


def test_ewma_markov_matches_monte_carlo():
    lam, L = 0.2, 2.0
    rng = np.random.default_rng(1)
    runs = []
    for _ in range(400):
        e, n = d.Ewma(lam, L), 0
        while True:
            n += 1
            if e.update(float(rng.standard_normal())):
                break
        runs.append(n)
    assert np.mean(runs) == pytest.approx(d.ewma_arl_markov(lam, L), rel=0.15)


def engine(**kw) -> d.TriggerEngine:
    cfg = d.TriggerConfig(**{"baseline_n": 10, "sample_period_s": 1.0, **kw})
    return d.TriggerEngine.create(cfg, d.ChartLimits.for_arl(1e6))


def test_limit_and_latch():
    eng = engine()
    assert eng.observe(0.0, 1e-4, 0.0, 0.0) is None
    trig = eng.observe(1.0, 0.75e-3, 0.0, 1.0)
    assert trig.kind == "limit" and trig.severity == pytest.approx(2.5)
    assert eng.observe(2.0, 0.9e-3, 0.0, 2.0) is None  # latched until reset
    eng.reset()
    assert eng.observe(3.0, 0.9e-3, 0.0, 0.0).kind == "limit"


def test_cusum_catches_drift_below_limit():
    rng = np.random.default_rng(0)
    eng = engine()
    t, fired = 0.0, None
    for i in range(400):
        drift = 0.0 if i < 50 else 1e-6 * (i - 50)  # 1 um/s after t=50 s, sigma 5 um
        fired = eng.observe(t, 1e-4 + drift + 5e-6 * rng.standard_normal(), 0.0, t)
        t += 1.0
        if fired:
            break
    assert fired is not None and fired.kind in ("cusum", "ewma")
    assert 1e-4 + 1e-6 * (t - 50) < 0.5e-3  # caught well before the hard limit


def test_payload_and_maintenance_triggers():
    eng = engine()
    eng.observe(0.0, 1e-4, 0.0, 0.0)
    assert eng.observe(0.1, 1e-4, 5.0, 0.1).kind == "payload_change"
    eng = engine(maintenance_period_s=100.0)
    assert eng.observe(0.0, 1e-4, 0.0, 50.0) is None
    assert eng.observe(1.0, 1e-4, 0.0, 100.0).kind == "maintenance"


def test_charts_sample_at_their_own_period():
    eng = engine()
    for i in range(100):  # 10 Hz telemetry, 1 Hz chart
        eng.observe(i * 0.1, 1e-4, 0.0, 0.0)
    assert len(eng.chart.samples) == 10 and eng.chart.ready


def test_a_clock_going_backwards_restarts_the_sampling():
    eng = engine()
    eng.observe(1e10, 1e-4, 0.0, 0.0)  # one far-future time
    for i in range(200):  # then the robot's real clock, at 10 Hz
        eng.observe(i * 0.1, 1e-4, 0.0, 0.0)
    assert eng.chart.ready  # sampling resumed from the real clock ...
    assert eng.last_sample_t == pytest.approx(19.0, abs=0.15)  # ... at its own period
