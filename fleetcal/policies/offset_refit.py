"""rl_bank's sixth member: the reference filter's model with its joint zero offsets refitted
to the latest batch, and held, with the offsets refitted to every batch since, through a step
fault.

A step fault (an encoder slip, a joint re-mastered) changes one joint's zero offset. One batch
of 8 points, 24 equations, fixes the six offsets at once; a filter needs several updates to
believe it, and meanwhile bends its other parameters to fit the step. Between faults this
member is the reference's model from just before it took the batch, its offsets refitted to
that batch. When the reference's score jumps on a batch (its mean squared point error over
its EWMA, above STEP_JUMP) and its residual there is a pattern in the offsets
(memory_bank.explained_fractions above STEP_FRACTION), the member keeps that pre-step model
for HOLD updates and refits only the offsets, to all the batches since the step at once,
while the reference absorbs the step. The refit is robust (soft-L1 at ROBUST_M per point, as
the filters' re-solve): fitted to one batch at a time without it, one bad batch during the
hold threw a suite episode's member to 0.77 mm. A batch of fewer than MIN_POINTS points is not
refitted (six offsets from as many equations would fit its noise exactly).

The learned selector, fitted on worlds where this member is rarely the best, does not report
it when a fault arrives (selector card); so rl_bank reports it itself for SHIELD updates from
the trigger on, the fault's own included (the fault shield), and mhe_bank can too
(`fault_shield`). On the validation episodes the trigger fired on every fault and nowhere
else, and this member was the cheapest of the six on nearly every update of the shield.
"""

from __future__ import annotations

import numpy as np

from fleetcal.cells.identifiability import stacked_jacobian
from fleetcal.cells.params import N_PARAMS, index
from fleetcal.cells.robot import N_JOINTS
from fleetcal.policies.bank_filter import BankFilter
from fleetcal.policies.base import CalibrationProblem

STEP_FRACTION = 0.9
STEP_JUMP = float(np.log(10.0))  # the score (a mean square) ten times its EWMA
HOLD = 10
SHIELD = HOLD  # the shield is the hold: the trigger's update and the nine after it
MIN_POINTS = 4
ITERATIONS = 2
ROBUST_M = 60e-6
_OFFSETS = np.array([index(j, "dtheta") for j in range(N_JOINTS)])


class OffsetRefit:
    """The member's full filter state z (geometric, then elastic parameters)."""

    def __init__(self, problem: CalibrationProblem, bank: BankFilter, z: np.ndarray) -> None:
        self.problem, self.bank = problem, bank
        self.cols = _OFFSETS[np.isin(_OFFSETS, problem.identifiable)]
        self.z = z.copy()
        self.hold = 0
        self.held: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # q, points, torques

    @property
    def x(self) -> np.ndarray:
        """The geometric estimate (39,)."""
        return self.z[:N_PARAMS]

    @property
    def shielding(self) -> bool:
        """Whether rl_bank reports this member now (the trigger and SHIELD - 1 updates
        after it)."""
        return self.hold > 0

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        return self.bank.predict_state(self.z, q, payload_kg)

    def update(
        self,
        reference_before: np.ndarray,
        batch: tuple[np.ndarray, np.ndarray, float] | None,
        offsets_fraction: float,
        jump: float,
    ) -> None:
        """Take one update: the reference's state before this batch, the batch (joints,
        points, payload kg; None when no point arrived), the offsets' explained fraction of
        the reference's residual on it and the reference's log score jump."""
        holding = self.hold > 0
        self.hold = max(self.hold - 1, 0)
        if not holding:
            self.held = []
            self.z = reference_before.copy()
        if batch is None or len(batch[0]) < MIN_POINTS:
            return
        q, points, payload = batch
        self.held.append((np.asarray(q, float), points, self.bank.torques(q, payload)))
        self.z = self._refit(self.z)
        if not holding and offsets_fraction > STEP_FRACTION and jump > STEP_JUMP:
            self.hold = HOLD

    def _refit(self, z: np.ndarray) -> np.ndarray:
        """z with its offsets refitted to every point of the held batches (robust
        Gauss-Newton, soft-L1 at ROBUST_M per point as the filters' re-solve: one outlier in a
        batch of eight would otherwise move six offsets)."""
        q = np.concatenate([b[0] for b in self.held])
        points = np.concatenate([b[1] for b in self.held])
        tau = np.concatenate([b[2] for b in self.held], axis=1)
        z = z.copy()
        trust = self.problem.trust_region[self.cols]
        for _ in range(ITERATIONS):
            r = points - self.bank.predict_state_at(z, q, tau)
            J = stacked_jacobian(self.problem.geom, z[:N_PARAMS], q)[:, self.cols]
            sw = np.repeat((1.0 + (r**2).sum(axis=1) / ROBUST_M**2) ** -0.25, 3)
            step = np.linalg.lstsq(J * sw[:, None], r.reshape(-1) * sw, rcond=None)[0]
            z[self.cols] += np.clip(step, -trust, trust)
        return z
