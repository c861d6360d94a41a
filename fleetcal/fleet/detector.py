"""Drift detection on each robot's error signal, sized for a fleet-wide false-alarm budget.

Pure module (numpy/scipy only). A one-sided CUSUM and a one-sided EWMA chart watch the robot's
estimated tool-point error after standardising it against an in-control baseline learnt right
after each calibration. With N robots each sampled every T s, a per-robot in-control ARL of
A0 samples gives N*H/(T*A0) false alarms per horizon H fleet-wide, so A0 is chosen from the
budget (see :func:`fleet_arl0`), not from the textbook 370. CUSUM's threshold comes from
Siegmund's approximation, checked against a Brook-Evans Markov chain; EWMA's from the chain.
Other triggers the paper names (payload/product change, periodic maintenance) and a hard
error limit live in :class:`TriggerEngine`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

SIEGMUND_CORRECTION = 1.166  # b = h + 1.166 (Siegmund 1985, normal observations)


def fleet_arl0(
    n_robots: int, sample_period_s: float, horizon_s: float, false_alarms: float
) -> float:
    """Per-robot in-control ARL (samples) for ``false_alarms`` per ``horizon_s`` fleet-wide."""
    samples = horizon_s / sample_period_s
    return max(n_robots, 1) * samples / false_alarms


def siegmund_arl(k: float, h: float, shift: float = 0.0) -> float:
    """ARL of the upper CUSUM S=max(0, S+z-k) > h on z~N(shift, 1) (Siegmund's approximation)."""
    d = shift - k
    b = h + SIEGMUND_CORRECTION
    if abs(d) < 1e-12:
        return b * b
    return (math.exp(-2.0 * d * b) + 2.0 * d * b - 1.0) / (2.0 * d * d)


def _bisect(f, lo: float, hi: float, target: float, iters: int = 80) -> float:
    """Root of increasing f(x) = target on [lo, hi]."""
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if f(mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def cusum_h_for_arl(arl0: float, k: float = 0.5) -> float:
    return _bisect(lambda h: siegmund_arl(k, h), 0.0, 100.0, arl0)


def cusum_arl_markov(k: float, h: float, shift: float = 0.0, m: int = 300) -> float:
    """Brook & Evans (1972) Markov-chain ARL of the upper CUSUM; an independent check."""
    w = 2.0 * h / (2 * m - 1)
    s = np.arange(m) * w
    upper = (np.arange(m) + 0.5) * w
    # P(S' < upper_j | S = s_i) with S' = S + z - k, z ~ N(shift, 1)
    cdf = ndtr(upper[None, :] - s[:, None] + k - shift)
    Q = np.diff(np.concatenate([np.zeros((m, 1)), cdf], axis=1), axis=1)
    arl = np.linalg.solve(np.eye(m) - Q, np.ones(m))
    return float(arl[0])


def ewma_sigma(lam: float) -> float:
    """Asymptotic std of the EWMA of unit-variance iid samples."""
    return math.sqrt(lam / (2.0 - lam))


def ewma_arl_markov(lam: float, L: float, shift: float = 0.0, m: int = 300) -> float:
    """ARL of the one-sided EWMA E=max(0,(1-lam)E+lam z) > L*sigma_E (reflecting at target)."""
    u = L * ewma_sigma(lam)
    w = 2.0 * u / (2 * m - 1)
    e = np.arange(m) * w
    upper = (np.arange(m) + 0.5) * w
    cdf = ndtr((upper[None, :] - (1.0 - lam) * e[:, None]) / lam - shift)
    Q = np.diff(np.concatenate([np.zeros((m, 1)), cdf], axis=1), axis=1)
    arl = np.linalg.solve(np.eye(m) - Q, np.ones(m))
    return float(arl[0])


@functools.lru_cache(maxsize=64)
def ewma_limit_for_arl(arl0: float, lam: float = 0.1) -> float:
    """L for the one-sided EWMA (150-state chain: within 1 % of 300 states at ARL0 ~ 3e7)."""
    return _bisect(lambda L: ewma_arl_markov(lam, L, m=150), 0.5, 8.0, arl0, iters=28)


@dataclass(frozen=True, slots=True)
class ChartLimits:
    """Design of both charts for one in-control ARL (in samples)."""

    arl0: float
    k: float
    h: float
    lam: float
    L: float

    @classmethod
    def for_arl(cls, arl0: float, k: float = 0.5, lam: float = 0.1) -> ChartLimits:
        h = cusum_h_for_arl(arl0, k)
        return cls(arl0=arl0, k=k, h=h, lam=lam, L=ewma_limit_for_arl(arl0, lam))


@dataclass(slots=True)
class Cusum:
    """Upper one-sided CUSUM on standardised samples: S_t = max(0, S_{t-1} + z_t - k)."""

    k: float
    h: float
    s: float = 0.0

    def update(self, z: float) -> bool:
        self.s = max(0.0, self.s + z - self.k)
        return self.s > self.h


@dataclass(slots=True)
class Ewma:
    """Upper one-sided EWMA, reflecting at target: E_t = max(0, (1-lam)E_{t-1} + lam z_t)."""

    lam: float
    L: float
    e: float = 0.0

    @property
    def limit(self) -> float:
        return self.L * ewma_sigma(self.lam)

    def update(self, z: float) -> bool:
        self.e = max(0.0, (1.0 - self.lam) * self.e + self.lam * z)
        return self.e > self.limit


@dataclass(slots=True)
class DriftChart:
    """Both charts for one robot, with a self-starting baseline (mean, std of the first
    ``baseline_n`` samples after a reset); ``sigma_floor`` keeps a near-constant signal from
    turning micrometres into alarms."""

    limits: ChartLimits
    baseline_n: int = 30
    sigma_floor: float = 5e-6
    samples: list[float] = field(default_factory=list)
    mu: float = math.nan
    sigma: float = math.nan
    cusum: Cusum | None = None
    ewma: Ewma | None = None

    def reset(self) -> None:
        self.samples.clear()
        self.mu = self.sigma = math.nan
        self.cusum = self.ewma = None

    @property
    def ready(self) -> bool:
        return self.cusum is not None

    def update(self, x: float) -> tuple[bool, bool]:
        """Feed one sample; return (cusum_alarm, ewma_alarm)."""
        if self.cusum is None or self.ewma is None:
            self.samples.append(x)
            if len(self.samples) >= self.baseline_n:
                a = np.asarray(self.samples)
                self.mu = float(a.mean())
                self.sigma = max(float(a.std(ddof=1)), self.sigma_floor)
                self.cusum = Cusum(self.limits.k, self.limits.h)
                self.ewma = Ewma(self.limits.lam, self.limits.L)
            return False, False
        z = (x - self.mu) / self.sigma
        return self.cusum.update(z), self.ewma.update(z)


@dataclass(frozen=True, slots=True)
class TriggerConfig:
    """Which triggers are on and their settings (SI units)."""

    limit_m: float = 0.5e-3
    use_limit: bool = True
    use_cusum: bool = True
    use_ewma: bool = True
    payload_change_kg: float | None = 0.5
    maintenance_period_s: float | None = None
    sample_period_s: float = 1.0
    baseline_n: int = 30
    sigma_floor_m: float = 5e-6


@dataclass(frozen=True, slots=True)
class Trigger:
    kind: str  # limit | cusum | ewma | payload_change | maintenance
    severity: float
    value: float


@dataclass(slots=True)
class TriggerEngine:
    """Per-robot trigger state. Fires at most once until :meth:`reset` (after a calibration)."""

    cfg: TriggerConfig
    chart: DriftChart
    last_payload: float | None = None
    last_sample_t: float = -math.inf
    latched: bool = False

    @classmethod
    def create(cls, cfg: TriggerConfig, limits: ChartLimits) -> TriggerEngine:
        return cls(cfg, DriftChart(limits, cfg.baseline_n, cfg.sigma_floor_m))

    def reset(self) -> None:
        self.chart.reset()
        self.latched = False
        self.last_sample_t = -math.inf

    def _sample_due(self, t: float) -> bool:
        """A chart sample every ``sample_period_s`` of sim time. A clock that went backwards
        (a robot restarted its sim clock, or one bogus future time was seen) starts the
        sampling again from ``t``: waiting for the old time to come back would turn the
        charts off for good."""
        return t < self.last_sample_t or t - self.last_sample_t >= self.cfg.sample_period_s

    def observe(
        self, t: float, error_m: float, payload_kg: float, since_cal_s: float
    ) -> Trigger | None:
        """Feed one telemetry sample (sim time ``t``); return a trigger, or None."""
        cfg = self.cfg
        prev_payload, self.last_payload = self.last_payload, payload_kg
        if self.latched:
            return None
        ratio = error_m / cfg.limit_m
        trig: Trigger | None = None
        if cfg.use_limit and error_m > cfg.limit_m:
            trig = Trigger("limit", 1.0 + ratio, error_m)
        elif (
            cfg.payload_change_kg is not None
            and prev_payload is not None
            and abs(payload_kg - prev_payload) >= cfg.payload_change_kg
        ):
            trig = Trigger("payload_change", 0.5 + 0.5 * min(ratio, 1.0), payload_kg)
        elif cfg.maintenance_period_s is not None and since_cal_s >= cfg.maintenance_period_s:
            trig = Trigger("maintenance", 0.3 + 0.3 * min(ratio, 1.0), since_cal_s)
        elif (cfg.use_cusum or cfg.use_ewma) and self._sample_due(t):
            self.last_sample_t = t
            c_alarm, e_alarm = self.chart.update(error_m)
            if cfg.use_cusum and c_alarm:
                trig = Trigger("cusum", 0.6 + 0.4 * min(ratio, 1.0), error_m)
            elif cfg.use_ewma and e_alarm:
                trig = Trigger("ewma", 0.6 + 0.4 * min(ratio, 1.0), error_m)
        if trig is not None:
            self.latched = True
        return trig
