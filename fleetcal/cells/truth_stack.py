"""Every arm's time-varying truth as arrays over the arm axis, stepped once per iteration.

Why: the ArmTruth objects (truth.py, effects.py, unmodelled.py) define each process one arm
at a time; stepping them arm by arm cost a 64-arm cell a millisecond of Python per iteration.
Here the same formulas run on (A,) and (A, 7) arrays in the same floating-point order (each
first-order lag's exp(-dt / tau) is taken once with math.exp, as FirstOrderTemperature.step
takes it), so every value is bitwise the one the objects compute; tests/cells/test_truth_stack.py
checks it. The objects stay the description of the truth: `gather` reads them, `scatter`
writes the stepped state back (CellSimulation does both whenever its truths are looked at).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fleetcal.cells import truth_kernels
from fleetcal.cells.robot import N_JOINTS, Robot
from fleetcal.cells.truth import ArmTruth

_J = N_JOINTS


def _decay(tau_s: float, dt_s: float) -> float:
    return math.exp(-dt_s / tau_s)


class TruthStack:
    """State and constants of A arms' truths: motor and link temperatures, wear drift,
    backlash bands, geometric errors. Rows are arms in cell order."""

    def __init__(self, truths: Sequence[ArmTruth], robots: Sequence[Robot], dt_s: float) -> None:
        self.dt = float(dt_s)
        self.a = np.stack([r.a for r in robots]).astype(float)
        self.d = np.stack([r.d for r in robots]).astype(float)
        self.tool = np.stack([r.tool_point for r in robots]).astype(float)
        self.gather(truths)

    def gather(self, truths: Sequence[ArmTruth]) -> None:
        """Read every field the iteration uses from the objects (they may have been edited)."""
        dt = self.dt
        th = [t.thermal for t in truths]
        self.x_geometric = np.stack([t.x_geometric for t in truths]).astype(float)
        self.alpha = np.array([t.alpha_per_K for t in th], dtype=float)
        self.thermal_on = np.array([t.enabled for t in th])
        self.motor_K = np.array([t.motor.value_K for t in th], dtype=float)
        self.motor_target = np.array([t.motor.target_K for t in th], dtype=float)
        self.motor_decay = np.array([_decay(t.motor.tau_s, dt) for t in th], dtype=float)
        links = [t.gradient.links for t in truths]
        self.link_K = np.array([[lk.value_K for lk in ls] for ls in links], float).reshape(
            -1, _J + 1
        )
        self.link_target = np.array([[lk.target_K for lk in ls] for ls in links], float).reshape(
            -1, _J + 1
        )
        self.link_decay = np.array(
            [[_decay(lk.tau_s, dt) for lk in ls] for ls in links], float
        ).reshape(-1, _J + 1)
        self.gradient_on = np.array([t.gradient.enabled for t in truths]) & self.thermal_on
        wear = [t.wear for t in truths]
        self.wear_on = np.flatnonzero([w.enabled for w in wear]).astype(np.int64)
        self.wear_sigma = np.array([w.offset_sigma_rad_per_sqrt_h for w in wear], dtype=float)
        self.wear_growth = np.array([w.backlash_growth_rad_per_h for w in wear], dtype=float)
        self.drift = np.stack([w.offset_drift for w in wear]).astype(float)
        self.band = np.stack([t.backlash.band for t in truths]).astype(float)
        self.sigma_m = np.array([t.repeatability.sigma_m for t in truths], dtype=float)

    def scatter(self, truths: Sequence[ArmTruth]) -> None:
        """Write the stepped state back into the objects."""
        motor, links = self.motor_K.tolist(), self.link_K.tolist()
        for a, t in enumerate(truths):
            t.thermal.motor.value_K = motor[a]
            for lk, v in zip(t.gradient.links, links[a], strict=True):
                lk.value_K = v
            t.wear.offset_drift[...] = self.drift[a]
            t.backlash.band = self.band[a].copy()

    def step(self, wear_normals: np.ndarray) -> None:
        """One iteration of dt: temperatures towards their targets, wear with its (A, 6)
        standard normals (Wear.apply), the bands' growth."""
        hours = self.dt / 3600.0
        truth_kernels.step_state(
            self.motor_K, self.motor_target, self.motor_decay, self.link_K, self.link_target,
            self.link_decay, self.wear_on, self.drift, np.ascontiguousarray(wear_normals),
            self.wear_sigma, math.sqrt(hours), self.band, self.wear_growth * hours,
        )  # fmt: skip

    def step_geometry(
        self, wear_normals: np.ndarray, ambient_K: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """step(wear_normals), then (parameters_with_gradient(), length_scale(ambient_K)) in
        one compiled call: what the twin is built from each iteration."""
        hours = self.dt / 3600.0
        return truth_kernels.step_twin_geometry(
            self.motor_K, self.motor_target, self.motor_decay, self.link_K, self.link_target,
            self.link_decay, self.wear_on, self.drift, np.ascontiguousarray(wear_normals),
            self.wear_sigma, math.sqrt(hours), self.band, self.wear_growth * hours,
            self.x_geometric, self.gradient_on, self.alpha, self.a, self.d, self.tool,
            self.thermal_on, float(ambient_K),
        )  # fmt: skip

    def true_parameters(self) -> np.ndarray:
        """Geometric truth right now (A, 39): ArmTruth.effective_parameters of every arm."""
        x = self.x_geometric.copy()
        x[:, 0 : 5 * _J : 5] += self.drift
        return x

    def parameters_with_gradient(self) -> np.ndarray:
        """What the twin is built from (A, 39): x_geometric + gradient offsets
        (ArmTruth.gradient_offsets) + the wear drift of the joint offsets."""
        return truth_kernels.twin_parameters(
            self.x_geometric, self.drift, self.gradient_on, self.link_K, self.motor_K,
            self.alpha, self.a, self.d, self.tool,
        )  # fmt: skip

    def length_scale(self, ambient_K: float) -> np.ndarray:
        """ThermalExpansion.length_scale of every arm (A,)."""
        grown = 1.0 + self.alpha * (ambient_K + self.motor_K)
        return np.where(self.thermal_on, grown, 1.0)

    def temperatures(self, ambient_K: float) -> np.ndarray:
        """True arm temperatures above nominal (A,): ambient + motor."""
        return ambient_K + self.motor_K
