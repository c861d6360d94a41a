"""rl_bank's sixth member: the reference filter's model with its joint zero offsets refitted
to each batch alone, and held through a step fault.

A step fault (an encoder slip, a joint re-mastered) changes one joint's zero offset. One batch
of 8 points, 24 equations, fixes the six offsets at once; a filter needs several updates to
believe it, and meanwhile bends its other parameters to fit the step. Between faults this
member is the reference's model from just before it took the batch, its offsets refitted to
that batch (the noise costs a few µm). When the reference's score jumps on a batch (its
mean squared point error over its EWMA, above STEP_JUMP) and its residual there is a pattern
in the offsets (memory_bank.explained_fractions above STEP_FRACTION), the member keeps that
pre-step model for HOLD updates, refitting only the offsets, while the reference absorbs the
step. A batch of fewer than MIN_POINTS points is not refitted (six offsets from as many
equations would fit its noise exactly). In a burst it is the worst member, which the
selector sees in the same fractions.

The learned selector, fitted on worlds where this member is rarely the best, does not report
it on the update a fault arrives (selector card, version 9); so rl_bank reports it itself for
SHIELD updates from the trigger on, the fault's own included. On the validation episodes the
trigger fired on every fault and nowhere else, and this member was the cheapest of all six on
each of those four updates.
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
SHIELD = 4
MIN_POINTS = 4
_OFFSETS = np.array([index(j, "dtheta") for j in range(N_JOINTS)])


class OffsetRefit:
    """The member's full filter state z (geometric, then elastic parameters)."""

    def __init__(self, problem: CalibrationProblem, bank: BankFilter, z: np.ndarray) -> None:
        self.problem, self.bank = problem, bank
        self.cols = _OFFSETS[np.isin(_OFFSETS, problem.identifiable)]
        self.z = z.copy()
        self.hold = 0
        self.shield = 0

    @property
    def x(self) -> np.ndarray:
        """The geometric estimate (39,)."""
        return self.z[:N_PARAMS]

    @property
    def shielding(self) -> bool:
        """Whether rl_bank reports this member now (the trigger and SHIELD - 1 updates
        after it)."""
        return self.shield > 0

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
        base = reference_before.copy() if self.hold == 0 else self.z.copy()
        self.hold = max(self.hold - 1, 0)
        self.shield = max(self.shield - 1, 0)
        if batch is not None and len(batch[0]) >= MIN_POINTS:
            q, p, payload = batch
            r = (p - self.bank.predict_state(base, q, payload)).reshape(-1)
            J = stacked_jacobian(self.problem.geom, base[:N_PARAMS], q)[:, self.cols]
            step = np.linalg.lstsq(J, r, rcond=None)[0]
            trust = self.problem.trust_region[self.cols]
            base[self.cols] += np.clip(step, -trust, trust)
            if self.hold == 0 and offsets_fraction > STEP_FRACTION and jump > STEP_JUMP:
                self.hold, self.shield = HOLD, SHIELD
        self.z = base
