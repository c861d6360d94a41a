"""Training regimes: every training episode draws its own world, so one policy learns when the
default EKF's memory is right and when it is not.

`random_regime(n_arms, episode, cfg)` builds a scenario from a generator seeded by the episode
number: 1-4 arms of the built-in robots (UR5, IRB 120; robot files such as
scenarios/robots/example_arm.yaml never appear, so they measure transfer), a pose program
(static, grid or trajectory), 2-8 points per iteration, a horizon and an iteration period, wear
rates, tracker outlier rates, and a random subset of disturbances: step joint faults of
0.02-0.3 deg, thermal ramps, payload changes, bursts, sensor dropouts, shared vibration. The
ranges live in `RegimeRanges` (the training config may override them).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from fleetcal.cells.scenario_loader import LoadedScenario, load_scenario

ROBOTS = ("ur5", "irb120")
RATED_KG = {"ur5": 5.0, "irb120": 3.0}


@dataclass(frozen=True)
class RegimeRanges:
    horizon: tuple[int, int] = (30, 80)
    per_iteration: tuple[int, int] = (2, 8)
    programs: tuple[str, ...] = ("grid", "grid", "static", "trajectory")
    periods_s: tuple[float, ...] = (60.0, 60.0, 600.0)
    fault_deg: tuple[float, float] = (0.02, 0.3)
    wear_deg_per_sqrt_h: tuple[float, float] = (0.001, 0.05)
    thermal_K: tuple[float, float] = (2.0, 12.0)
    outlier_rate: tuple[float, float] = (0.0005, 0.01)
    # Bursts up to the paper's burst environment (noise x20, 20 % outliers, 200 um shake).
    burst_noise_factor: tuple[float, float] = (3.0, 25.0)
    burst_outlier_rate: tuple[float, float] = (0.02, 0.3)
    burst_amplitude_um: tuple[float, float] = (10.0, 250.0)
    p_fault: float = 0.45
    p_second_fault: float = 0.15
    p_thermal: float = 0.35
    p_payload: float = 0.35
    p_burst: float = 0.3
    p_dropout: float = 0.25
    p_vibration: float = 0.2
    validation_count: int = 12
    spacing_m: tuple[float, float] = (1.3, 2.2)
    # Production paths (off by default, and then not drawn, so the RL policy's worlds stay
    # as they were): a trajectory program gets this chance of a short repeating cycle
    # (trajectory_cycle poses) carrying a part for half of it, up to 0.6 of rated payload.
    p_production_path: float = 0.0
    trajectory_cycle: tuple[int, int] = (6, 16)
    # A few fixed points (off by default, and then not drawn): a static program gets this
    # chance of a set of few_static_count points, every one measured at every iteration, as
    # on the suite's static_point scenarios.
    p_few_static: float = 0.0
    few_static_count: tuple[int, int] = (6, 16)

    @staticmethod
    def from_dict(d: dict[str, Any] | None) -> RegimeRanges:
        base = RegimeRanges()
        if not d:
            return base
        known = asdict(base)
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ValueError(f"regimes: unknown key(s) {unknown}; valid: {sorted(known)}")
        for key, value in d.items():
            _check_range(key, value, known[key])
        return replace(base, **{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


CHOICES = ("programs", "periods_s")  # drawn from the list; every other tuple is (low, high)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _check_range(key: str, value: Any, default: Any) -> None:
    """One override against its default's shape; the message names the key and the shape."""
    if isinstance(default, tuple):
        if not isinstance(value, list | tuple) or not value:
            kind = "a non-empty list" if key in CHOICES else "a [low, high] pair"
            raise ValueError(f"regimes: {key} expected {kind}, got {value!r}")
        want = str if isinstance(default[0], str) else None
        ok = all(isinstance(v, str) if want else _is_number(v) for v in value)
        if key not in CHOICES:
            ok = ok and len(value) == 2 and value[0] <= value[1]
        if not ok:
            what = "strings" if want else "numbers"
            shape = f"a non-empty list of {what}" if key in CHOICES else "a [low, high] pair"
            raise ValueError(f"regimes: {key} expected {shape}, got {value!r}")
    elif isinstance(default, int):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ValueError(f"regimes: {key} expected an integer, got {value!r}")
    elif not _is_number(value):
        raise ValueError(f"regimes: {key} expected a number, got {value!r}")
    elif key.startswith("p_") and not 0.0 <= value <= 1.0:
        raise ValueError(f"regimes: {key} is a probability, expected 0 to 1, got {value!r}")


def regime_dict(n_arms: int, episode: int, r: RegimeRanges = RegimeRanges()) -> dict[str, Any]:
    """The scenario document (plain dict) of one training episode."""
    rng = np.random.default_rng(np.random.SeedSequence(entropy=episode, spawn_key=(n_arms, 11)))
    K = int(rng.integers(r.horizon[0], r.horizon[1] + 1))
    models = [str(rng.choice(ROBOTS)) for _ in range(n_arms)]
    spacing = float(rng.uniform(*r.spacing_m))
    robots = []
    for i, m in enumerate(models):
        y = (i - (n_arms - 1) / 2) * spacing
        yaw = float(rng.choice([0.0, 90.0, 180.0, -90.0]))
        payload = float(rng.uniform(0, 0.6 * RATED_KG[m])) if rng.random() < 0.3 else 0.0
        robots.append(
            {
                "id": f"a{i}",
                "model": m,
                "base": {"position_m": [0.0, y, 0.0], "rpy_deg": [0.0, 0.0, yaw]},
                "payload_kg": round(payload, 3),
            }
        )
    ids = [rb["id"] for rb in robots]
    program = str(rng.choice(r.programs))
    period = float(rng.choice(r.periods_s))
    wear = float(np.exp(rng.uniform(*np.log(r.wear_deg_per_sqrt_h))))
    dist: list[dict[str, Any]] = []

    def start(lo: int = 3, tail: int = 8) -> int:
        """A start inside the horizon (the same draw as ever; clamped only where K <= lo)."""
        return min(int(rng.integers(lo, max(lo + 1, K - tail))), K - 1)

    n_faults = int(rng.random() < r.p_fault) + int(rng.random() < r.p_second_fault)
    for _ in range(n_faults):
        dist.append(
            {
                "type": "joint_fault",
                "start": start(),
                "joint": int(rng.integers(1, 7)),
                "offset_deg": float(
                    rng.choice([-1, 1]) * np.exp(rng.uniform(*np.log(r.fault_deg)))
                ),
                "robots": [str(rng.choice(ids))],
            }
        )
    if rng.random() < r.p_thermal:
        dist.append(
            {"type": "thermal_ramp", "start": start(0), "delta_K": float(rng.uniform(*r.thermal_K))}
        )
    if rng.random() < r.p_payload:
        who = [str(rng.choice(ids))]
        m = models[ids.index(who[0])]
        dist.append(
            {
                "type": "payload_change",
                "start": start(),
                "robots": who,
                "payload_kg": round(float(rng.uniform(0.0, RATED_KG[m])), 3),
            }
        )
    if rng.random() < r.p_burst:
        dist.append(
            {
                "type": "burst",
                "start": start(),
                "duration": int(rng.integers(2, 9)),
                "noise_factor": float(np.exp(rng.uniform(*np.log(r.burst_noise_factor)))),
                "outlier_rate": float(rng.uniform(*r.burst_outlier_rate)),
                "amplitude_um": float(np.exp(rng.uniform(*np.log(r.burst_amplitude_um)))),
            }
        )
    if rng.random() < r.p_dropout:
        dist.append(
            {
                "type": "sensor_dropout",
                "start": start(),
                "duration": int(rng.integers(3, 12)),
                "dropout_rate": float(rng.uniform(0.3, 0.95)),
            }
        )
    if rng.random() < r.p_vibration:
        dist.append(
            {
                "type": "vibration",
                "start": start(),
                "duration": int(rng.integers(3, 10)),
                "amplitude_um": float(rng.uniform(10.0, 60.0)),
            }
        )
    tracker_outliers = float(np.exp(rng.uniform(*np.log(r.outlier_rate))))
    backlash = float(rng.uniform(0.0, 0.5))
    poses: dict[str, Any] = {
        "program": program,
        "count": 64,
        "per_iteration": int(rng.integers(r.per_iteration[0], r.per_iteration[1] + 1)),
    }
    if program == "trajectory" and r.p_production_path and rng.random() < r.p_production_path:
        lightest = min(RATED_KG[m] for m in models)
        poses["count"] = int(rng.integers(r.trajectory_cycle[0], r.trajectory_cycle[1] + 1))
        poses["cycle_payload_kg"] = round(float(rng.uniform(0.0, 0.6 * lightest)), 3)
    if program == "static" and r.p_few_static and rng.random() < r.p_few_static:
        few = int(rng.integers(r.few_static_count[0], r.few_static_count[1] + 1))
        poses["count"] = poses["per_iteration"] = few
    return {
        "name": f"regime_{n_arms}arm_{episode}",
        "seed": int(episode % 2**31),
        "episodes": 1,
        "iterations": K,
        "iteration_period_s": period,
        "cell": {
            "robots": robots,
            "tracker": {"outlier_rate": tracker_outliers, "position_m": [2.5, 0.0, 1.0]},
        },
        "effects": {
            "wear": {
                "offset_deg_per_sqrt_h": wear,
                "backlash_arcmin_per_h": backlash,
            }
        },
        "poses": poses,
        "validation": {"count": r.validation_count, "iso_cycles": 2},
        "disturbances": dist,
        "calibrators": [{"name": "ekf", "kind": "ekf"}],
    }


def random_regime(n_arms: int, episode: int, r: RegimeRanges = RegimeRanges()) -> LoadedScenario:
    """The regime validated from its dict: a YAML round trip gives the same scenario
    (tests/policies/test_regimes.py) at 14x the cost, a fifth of a training rollout."""
    return load_scenario(regime_dict(n_arms, episode, r))


class RegimeWorld:
    """The SteeredCells world callable: cell slot c with n arms gets random_regime(n, episode)."""

    def __init__(self, arms_per_cell: list[int], ranges: RegimeRanges = RegimeRanges()) -> None:
        self.arms_per_cell, self.ranges = arms_per_cell, ranges

    def __call__(self, cell: int, episode: int) -> LoadedScenario:
        return random_regime(self.arms_per_cell[cell], episode, self.ranges)


class FixedWorld:
    """Every cell slot runs the same scenario on fresh episodes (evaluation, ablations)."""

    def __init__(self, loaded: LoadedScenario) -> None:
        self.loaded = loaded

    def __call__(self, cell: int, episode: int) -> LoadedScenario:
        return self.loaded
