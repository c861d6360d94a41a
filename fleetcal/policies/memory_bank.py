"""A bank of fading-memory filters, and the choice of which one to report.

No single memory length is right for every regime: forgetting pays under wear and after a
fault, and costs under bursts and thermal ramps (docs/benchmarks.md). A bank runs one
mhe_elastic filter per forget in BANK_FORGETS on the same batches (the rows of one filter,
policies/bank_filter.py) and reports one member's estimate. The members never see which one
is reported, so the cost of every choice at every update is known exactly, in simulation:
choosing is a supervised problem, not a counterfactual one (policies/bank_selector.py fits it).

Each member is scored prequentially: before it takes a batch it predicts the batch's points,
and the score is the mean squared point error clipped at SCORE_CLIP_M (one outlier or burst
point counts as at most that). `mhe_bank` reports the member with the lowest EWMA of that
score (EWMA weight 0.2); for the first WARMUP updates it reports REFERENCE (mhe_fading's
0.15). `rl_bank` reports a blend of members that a learned selector weighs from the scores'
features and from where the updated members' estimates part (estimate_parting): scores alone
cannot tell a thermal ramp, where memory pays, from wear, where forgetting does; and from how
much of the batch's residual the joint offsets explain (explained_fractions): on one update a step
fault's and a burst's scores jump alike, but only a fault is a pattern in the offsets.
rl_bank's members are the four forgets, an ungated tracker (TRACKER_OPTIONS) and the offset
refit (policies/offset_refit.py), reported through a step fault by both rl_bank and, with
`fault_shield`, mhe_bank.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.identifiability import stacked_jacobian
from fleetcal.cells.params import ANGULAR, N_PARAMS, index
from fleetcal.cells.robot import N_JOINTS
from fleetcal.policies.bank_filter import BankFilter
from fleetcal.policies.base import CalibrationProblem, Calibrator
from fleetcal.policies.elastic_kalman import (
    ElasticKalmanCalibrator,
    FadingMovingHorizonCalibrator,
)
from fleetcal.policies.offset_refit import OffsetRefit
from fleetcal.policies.options import check_options
from fleetcal.policies.thermal_compensation import compensation_for

BANK_FORGETS = (0.0, 0.07, 0.15, 0.35)
#: rl_bank's fifth member: the plain elastic EKF (no re-solve window) without a gate and with
#: three times the default drift rates. Under steady wear a random walk follows the drift
#: that a 40-batch window, holding the state constant inside it, averages away (the suite's
#: oracle on component wear is ekf_elastic without a gate); a ceiling study on the
#: validation episodes put it ahead of every other fifth member tried (selector card).
TRACKER_OPTIONS = {
    "gate": 1e6,
    "drift_length_um_per_sqrt_h": 30.0,
    "drift_angle_deg_per_sqrt_h": 0.009,
}
MEMBER_NAMES = (
    *(f"mhe_elastic[forget {f:g}]" for f in BANK_FORGETS),
    "ekf_elastic[gate 1e+06, noise x3]",
    "mhe_fading, joint offsets refitted to the batch (offset_refit)",
)
REFERENCE = 2  # mhe_fading's forget: reported until the scores mean something
REFIT = len(BANK_FORGETS) + 1  # rl_bank's sixth member (policies/offset_refit.py)
WARMUP = 3
SCORE_CLIP_M = 0.5e-3
SCORE_EWMA = 0.2
FEATURE_EWMAS = (0.1, 0.2, 0.3)
_TINY = 1e-12
#: the selector's members (mhe_bank's rule chooses among the forgets only)
N_MEMBERS = len(MEMBER_NAMES)


def feature_dims(members: int) -> tuple[int, int, int]:
    """Lengths of the scores' block, the estimates' parting and the jumps for a bank of
    `members`: per-member blocks (relative EWMA and reference level per weight, raw, the
    rule's choice) plus six context columns and the neighbours' block with its flag; the
    parting per parameter group and member but the reference; each member's jump and the
    largest."""
    score = len(FEATURE_EWMAS) * (members + 1) + 2 * members + 6 + members + 1
    return score, len(PARTING_GROUPS) * (members - 1), members + 1


#: where each member's estimate parts from the reference's, in three parameter groups: joint
#: zero offsets (wear and faults move these), the other angles, and the lengths (a thermal
#: ramp moves these); floors in rad, rad and m (below them a difference counts as none)
_THETA = np.zeros(N_PARAMS, bool)
_THETA[[index(j, "dtheta") for j in range(N_JOINTS)]] = True
PARTING_GROUPS = ((_THETA, 1e-5), (ANGULAR & ~_THETA, 1e-5), (~ANGULAR, 1e-6))
#: the jumps: per member, this batch's log score over its EWMA (weight 0.2) before the batch,
#: and the largest: a fault is a step in the scores, wear and a ramp are slow
SCORE_FEATURE_DIM, PARTING_DIM, JUMP_DIM = feature_dims(N_MEMBERS)
#: the neighbours' block (their mean relative scores and its flag): the score block's tail
NEIGHBOUR_COLUMNS = slice(SCORE_FEATURE_DIM - (N_MEMBERS + 1), SCORE_FEATURE_DIM)
#: the batch's fit: per member, its score on this batch after taking it over its score
#: before. A fault is a pattern the model explains (the score falls); a burst is noise it
#: cannot (the score stays), which is what tells a member that followed a fault from one
#: that followed a burst
FIT_DIM = N_MEMBERS
#: the batch's shape: per parameter group, the fraction of the reference member's residual
#: on this batch (before it took it) that the group's identifiable columns explain. A step
#: fault is a pattern in the joint offsets and explained by them; a burst is noise, which
#: six columns of twenty-four equations explain a quarter of. On one update a fault's and a
#: burst's scores jump alike; this is what tells them apart (selector card, version 8)
EXPLAINED_DIM = len(PARTING_GROUPS)
FEATURE_DIM = SCORE_FEATURE_DIM + PARTING_DIM + JUMP_DIM + FIT_DIM + EXPLAINED_DIM


def batch_score(predicted: np.ndarray, points: np.ndarray) -> float:
    """Mean squared point error (m^2) of predicted (n, 3) against points (n, 3), each point's
    square clipped at SCORE_CLIP_M^2."""
    d2 = np.sum((predicted - points) ** 2, axis=1)
    return float(np.mean(np.minimum(d2, SCORE_CLIP_M**2)))


class BankScores:
    """The members' score EWMAs at FEATURE_EWMAS and the features a selector reads."""

    def __init__(self, members: int = N_MEMBERS, rule_members: int | None = None) -> None:
        self.members = members
        self.rule_members = members if rule_members is None else rule_members
        self.ewma: list[np.ndarray | None] = [None] * len(FEATURE_EWMAS)
        self.raw = np.zeros(members)
        self.jump = np.zeros(members)
        self.last: np.ndarray | None = None  # this update's scores, before the members took it
        self.updates = 0

    def observe(self, scores: np.ndarray | None) -> None:
        """This update's scores (M,), or None when no point arrived (the EWMAs hold)."""
        self.last = scores
        if scores is None:
            self.raw = np.zeros(self.members)
            self.jump = np.zeros(self.members)
        else:
            log_s = np.log(scores + _TINY)
            self.raw = log_s - log_s[REFERENCE]
            before = self.ewma[FEATURE_EWMAS.index(SCORE_EWMA)]
            self.jump = np.zeros(self.members) if before is None else log_s - np.log(before + _TINY)
            for i, lam in enumerate(FEATURE_EWMAS):
                e = self.ewma[i]
                self.ewma[i] = scores.copy() if e is None else (1 - lam) * e + lam * scores
        self.updates += 1

    def _level(self, i: int) -> np.ndarray:
        e = self.ewma[i]
        return np.zeros(self.members) if e is None else e

    def jumps(self) -> np.ndarray:
        """(JUMP_DIM,) float32: each member's score jump on this batch and the largest, / 3."""
        return (np.append(self.jump, self.jump.max()) / 3).astype(np.float32)

    def fit(self, after: np.ndarray | None) -> np.ndarray:
        """(FIT_DIM,) float32: log of each member's score on this batch after taking it over
        before, / 3; zeros when no point arrived."""
        if after is None or self.last is None:
            return np.zeros(self.members, np.float32)
        return ((np.log(after + _TINY) - np.log(self.last + _TINY)) / 3).astype(np.float32)

    def rule_choice(self) -> int:
        """mhe_bank's choice: the lowest EWMA (weight SCORE_EWMA), REFERENCE while warming up."""
        if self.updates <= WARMUP:
            return REFERENCE
        return int(np.argmin(self._level(FEATURE_EWMAS.index(SCORE_EWMA))[: self.rule_members]))

    def relative(self) -> np.ndarray:
        """log EWMA (weight 0.1) of each member over the reference's: the neighbours' block."""
        le = np.log(self._level(0) + _TINY)
        return le - le[REFERENCE]

    def features(
        self, ctx: IterationContext, points: int, neighbours: np.ndarray | None
    ) -> np.ndarray:
        """(SCORE_FEATURE_DIM,) float32: per EWMA weight the members' log EWMA relative to the
        reference and the reference's own level; this batch's raw relative scores; the
        rule's choice one-hot; context; the mean of the neighbours' relative blocks."""
        parts = []
        for i in range(len(FEATURE_EWMAS)):
            le = np.log(self._level(i) + _TINY)
            parts += [le - le[REFERENCE], [le[REFERENCE] / 10 + 1.5]]
        parts += [self.raw, np.eye(self.members)[self.rule_choice()]]
        parts.append(
            [
                ctx.temperature_change_K / 10,
                ctx.payload_fraction,
                min(ctx.iteration / 100, 1.0),
                ctx.lost_fraction,
                np.log10(ctx.period_s / 60),
                points / 8,
            ]
        )
        if neighbours is None:
            parts += [np.zeros(self.members), [0.0]]
        else:
            parts += [neighbours, [1.0]]
        return np.concatenate([np.asarray(p, float) for p in parts]).astype(np.float32)


def explained_fractions(r: np.ndarray, J: np.ndarray, identifiable: np.ndarray) -> np.ndarray:
    """(EXPLAINED_DIM,) float32: per parameter group, 1 - |r - J_g b|^2 / |r|^2 for the least
    squares b on the group's identifiable columns of J (3n, 39); zeros for a zero residual."""
    rr = float(r @ r)
    out = np.zeros(EXPLAINED_DIM, np.float32)
    if rr <= 0.0:
        return out
    ident = np.zeros(N_PARAMS, bool)
    ident[identifiable] = True
    for g, (group, _) in enumerate(PARTING_GROUPS):
        cols = J[:, group & ident]
        if cols.shape[1]:
            b = np.linalg.lstsq(cols, r, rcond=None)[0]
            e = r - cols @ b
            out[g] = 1.0 - float(e @ e) / rr
    return out


def estimate_parting(estimates: Sequence[np.ndarray]) -> np.ndarray:
    """(PARTING_DIM,) float32: per parameter group, per member but the reference, log10 of the
    RMS difference of its estimate from the reference's over the group's floor, over 3."""
    x = np.asarray(estimates, float)
    d = np.delete(x - x[REFERENCE], REFERENCE, axis=0)
    parts = [
        (np.log10(np.sqrt(np.mean(d[:, g] ** 2, axis=1)) + floor) - np.log10(floor)) / 3
        for g, floor in PARTING_GROUPS
    ]
    return np.concatenate(parts).astype(np.float32)


class MemoryBankCalibrator(Calibrator):
    """`mhe_bank`: the bank with the lowest-score rule (module docstring). With
    `fault_shield` it also runs the offset refit (policies/offset_refit.py) and reports it
    while its fault trigger holds, as rl_bank does: the classic half of rl_bank's fault
    handling, to measure what the learned selector adds to it."""

    name = "mhe_bank"
    with_tracker = False  # the fifth member (TRACKER_OPTIONS): rl_bank's, not the rule's

    def __init__(
        self, fault_shield: bool = False, thermal: bool = False, robust_prior: bool = False
    ) -> None:
        opts = {"fault_shield": fault_shield, "thermal": thermal, "robust_prior": robust_prior}
        check_options("mhe_bank", opts)
        self.fault_shield = fault_shield
        self.thermal = thermal
        self.robust_prior = robust_prior

    def reset(self, problem: CalibrationProblem) -> np.ndarray:
        x = super().reset(problem)
        # every member's tuning but its forget
        member = FadingMovingHorizonCalibrator(robust_prior=self.robust_prior)
        self.bank = BankFilter(problem, BANK_FORGETS, member.tuning, member.prior)
        # Every member sees the points at the reference temperature; what the bank reports
        # and predicts is moved to the current reading (policies/thermal_compensation.py).
        self.compensation = compensation_for(problem, self.thermal)
        self._moved: list[MeasurementBatch] = []
        self.tracker: ElasticKalmanCalibrator | None = None
        if self.with_tracker:
            self.tracker = ElasticKalmanCalibrator(**TRACKER_OPTIONS)
            self.tracker.reset(problem)
        self.refit: OffsetRefit | None = None
        if self.with_tracker or self.fault_shield:
            self.refit = OffsetRefit(problem, self.bank, self.bank.ekf.x[REFERENCE])
        self.members = self.bank.rows + int(self.tracker is not None) + int(self.refit is not None)
        self._shape: np.ndarray | None = None
        self.batch_predictions: np.ndarray | None = None
        # rl_bank's bank keeps the rule over every member (a selector input); the shielded
        # classic's rule chooses among the forgets only, as without the refit.
        rule = None if self.with_tracker else self.bank.rows
        self.scores = BankScores(self.members, rule)
        self.chosen = REFERENCE
        self.weights: np.ndarray | None = None  # a reported mixture of members; None: `chosen`
        self.k = 0
        self._scored_for: list[MeasurementBatch] | None = None
        self._batch: tuple[np.ndarray, np.ndarray, float] | None = None  # q, points, payload
        self._residual: np.ndarray | None = None  # the reference's on this batch, before it
        self._reference_x: np.ndarray | None = None  # ...and the estimate it came from
        self._points = 0
        self.neighbours: np.ndarray | None = None  # set by a cell's observe step, if any
        return x

    def score(self, batches: list[MeasurementBatch], ctx: IterationContext | None) -> None:
        """Score every member on this iteration's batches before any takes them (once)."""
        if self._scored_for is batches:
            return
        self._scored_for = batches  # what arrived (the identity update checks)
        if self.compensation is not None:
            self.compensation.observe(ctx)
            batches = self.compensation.to_reference(batches, self.bank.x[REFERENCE])
        self._moved = batches
        n = sum(len(b) for b in batches)
        scores = None
        self._batch = None
        if n:
            q = np.concatenate([b.q for b in batches])
            p = np.concatenate([b.points for b in batches])
            payload = self._payload(ctx)
            self._batch = (q, p, payload)
            predicted = self.reference_members(q, payload)
            scores = np.array([batch_score(predicted[j], p) for j in range(self.members)])
            self._residual = (p - predicted[REFERENCE]).reshape(-1)
            self._reference_x = self.bank.x[REFERENCE].copy()
        self._shape = None
        self.scores.observe(scores)
        self._points = n

    def current_features(self, ctx: IterationContext) -> np.ndarray:
        """The selector's input for this iteration: the scores' block (call score before the
        members update), where the updated members' estimates part (call after), the
        scores' jumps and how well each updated member now fits the batch."""
        base = self.scores.features(ctx, self._points, self.neighbours)
        parting = estimate_parting(self.estimates())
        after = None
        self.batch_predictions = None
        if self._batch is not None:
            q, p, payload = self._batch
            predicted = self.reference_members(q, payload)
            self.batch_predictions = predicted  # the updated members' (M, n, 3) on this batch
            after = np.array([batch_score(predicted[j], p) for j in range(self.members)])
        return np.concatenate(
            [base, parting, self.scores.jumps(), self.scores.fit(after), self.batch_shape()]
        )

    def batch_shape(self) -> np.ndarray:
        """(EXPLAINED_DIM,) float32: explained_fractions of the reference's residual on this
        update's batch, before it took it (zeros without points); computed once per batch."""
        if self._shape is None:
            self._shape = np.zeros(EXPLAINED_DIM, np.float32)
            if self._batch is not None and self._residual is not None:
                J = stacked_jacobian(self.problem.geom, self._reference_x, self._batch[0])
                self._shape = explained_fractions(self._residual, J, self.problem.identifiable)
        return self._shape

    def _extra(self) -> list[ElasticKalmanCalibrator | OffsetRefit]:
        """The members after the forgets, in order: the tracker, then the refit."""
        return [m for m in (self.tracker, self.refit) if m is not None]

    @property
    def refit_member(self) -> int:
        """The refit's member index (the last member)."""
        return self.members - 1

    def estimates(self) -> np.ndarray:
        """Every member's geometric estimate (members, 39)."""
        extra = self._extra()
        if not extra:
            return self.bank.x
        return np.concatenate([self.bank.x, *(m.x[None] for m in extra)])

    def predict_members(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Every member's tool points (members, N, 3) at joints q (N, 6), at the current
        temperature readings."""
        ref = self.reference_members(q, payload_kg)
        return ref + self._thermal_move(q)

    def _thermal_move(self, q: np.ndarray) -> np.ndarray | float:
        """What the current readings add to a member's tool points at q (N, 6): one
        Jacobian for every member (their states differ by far too little to matter)."""
        comp = self.compensation
        if comp is None:
            return 0.0
        zero = np.zeros((len(q), 3))
        return comp.points_now(zero, self.bank.x[REFERENCE], np.asarray(q, float))

    def reference_members(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Every member's tool points at the reference temperature (what it was fitted to)."""
        rows = self.bank.predict_all(q, payload_kg)
        extra = self._extra()
        if not extra:
            return rows
        return np.concatenate([rows, np.stack([m.predict(q, payload_kg) for m in extra])])

    def predict_member(self, j: int, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        """Member j's tool points (N, 3) at the current temperature readings."""
        if j < self.bank.rows:
            ref = self.bank.predict(j, q, payload_kg)
        else:
            ref = self._extra()[j - self.bank.rows].predict(q, payload_kg)
        return ref + self._thermal_move(q)

    def _payload(self, ctx: IterationContext | None) -> float:
        if ctx is None:
            return 0.0
        return float(ctx.payload_fraction * self.bank.rated_kg)

    def shielded(self) -> bool:
        """Whether the fault shield reports the refit on this update."""
        return self.fault_shield and self.refit is not None and self.refit.shielding

    def choose(self, ctx: IterationContext) -> int:
        return self.refit_member if self.shielded() else self.scores.rule_choice()

    def update(
        self, batches: list[MeasurementBatch], context: IterationContext | None = None
    ) -> np.ndarray:
        ctx = context if context is not None else IterationContext(iteration=self.k, horizon=0)
        self.score(batches, ctx)
        self._scored_for = None
        batches = self._moved  # at the reference temperature when compensated
        before = self.bank.ekf.x[REFERENCE].copy()
        self.bank.update(batches, ctx)
        if self.tracker is not None:
            self.tracker.update(batches, ctx)
        if self.refit is not None:
            jump = float(self.scores.jump[REFERENCE])
            self.refit.update(before, self._batch, float(self.batch_shape()[0]), jump)
        self.chosen = self.choose(ctx)
        self.k += 1
        est = self.estimates()
        x = est[self.chosen] if self.weights is None else self.weights @ est
        self.x = x.copy() if self.compensation is None else self.compensation.report(x)
        return self.x.copy()

    def predict(self, q: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
        if self.weights is None:
            return self.predict_member(self.chosen, q, payload_kg)
        ref = np.tensordot(self.weights, self.reference_members(q, payload_kg), axes=1)
        return ref + self._thermal_move(q)


class SelectorBank(MemoryBankCalibrator):
    """The bank rl_bank chooses from: the four forgets and the tracker (MEMBER_NAMES); on
    its own it reports the lowest-score rule's choice (the training worlds' bank)."""

    with_tracker = True

    def __init__(
        self, fault_shield: bool = False, thermal: bool = True, robust_prior: bool = False
    ) -> None:
        super().__init__(fault_shield, thermal, robust_prior)


def neighbour_means(relative: Sequence[np.ndarray]) -> list[np.ndarray | None]:
    """Per arm, the mean of the other arms' relative blocks; None for a single arm."""
    if len(relative) < 2:
        return [None] * len(relative)
    total = np.sum(relative, axis=0)
    return [(total - r) / (len(relative) - 1) for r in relative]


__all__ = [
    "BANK_FORGETS",
    "FEATURE_DIM",
    "MEMBER_NAMES",
    "NEIGHBOUR_COLUMNS",
    "N_MEMBERS",
    "TRACKER_OPTIONS",
    "BankScores",
    "MemoryBankCalibrator",
    "SelectorBank",
    "batch_score",
    "estimate_parting",
    "explained_fractions",
    "neighbour_means",
]
