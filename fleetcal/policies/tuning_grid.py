"""The classic calibrators at their one default tuning, and the tuning grid the regime suite's
oracle row searches.

A real user picks one tuning and keeps it; the oracle picks, per scenario, the grid point with
the lowest time-averaged error E_T over the very seeds it is scored on. It is a ceiling for
what tuning a classic can reach, not a method anyone can deploy. Each grid axis is the knob
that sets the estimator's memory or step, the quantity whose right value changes with the
regime:

- lm: sliding window of batches (default: the whole history).
- lm_elastic: sliding window of batches (default: the whole history).
- iterative_jacobian: step gain on the damped Gauss-Newton step (default 0.35).
- ekf: process noise, both random-walk rates scaled together (default 10 um and 0.003 deg per
  sqrt(h)); larger means shorter memory.
- ekf_elastic: the chi-square gate (default 16.27, the 99.9 % point of 3 dof): a fault or wear
  moves every point of a batch, which a tight gate rejects, while bursts need it tight; and
  the process noise, as for ekf.
- mhe_elastic: the gate, as for ekf_elastic, and a shorter re-solve window (10 batches of the
  default 40): the knobs the shipped policy steers.

mhe_fading, mhe_elastic with a fading memory (forget 0.15 per update), is a default row: its
one tuning was chosen on the validation episodes the policy is selected on, as the policy is
one checkpoint for every regime, and it is the policy's "forget now" held constant.

mhe_bank runs mhe_elastic at forgets 0, 0.07, 0.15 and 0.35 side by side and reports the
one whose predictions of the incoming batches were best lately (policies/memory_bank.py): a
default row with no knob of its own.

The default of every axis is a grid point too, so the oracle is never worse than the best
default on E_T.
"""

from __future__ import annotations

from fleetcal.cells.scenario_schema import CalibratorEntry

DEFAULT_CLASSICS: tuple[CalibratorEntry, ...] = (
    CalibratorEntry(name="lm", kind="lm"),
    CalibratorEntry(name="lm_elastic", kind="lm_elastic"),
    CalibratorEntry(name="iterative_jacobian", kind="iterative_jacobian"),
    CalibratorEntry(name="ekf", kind="ekf"),
    CalibratorEntry(name="ekf_elastic", kind="ekf_elastic"),
    CalibratorEntry(name="mhe_elastic", kind="mhe_elastic"),
    CalibratorEntry(name="mhe_fading", kind="mhe_fading"),
    CalibratorEntry(name="mhe_bank", kind="mhe_bank"),
)

LM_WINDOWS = (5, 10, 20)
LM_ELASTIC_WINDOWS = (10, 20)
IJ_GAINS = (0.2, 0.5, 0.8)
EKF_NOISE_SCALES = (3.0, 10.0, 30.0, 100.0)
EKF_LENGTH_UM_PER_SQRT_H = 10.0  # KalmanCalibrator's defaults, scaled together
EKF_ANGLE_DEG_PER_SQRT_H = 0.003
EKF_ELASTIC_GATES = (100.0, 1e6)
EKF_ELASTIC_NOISE_SCALES = (10.0,)
MHE_GATES = (1e6,)
MHE_WINDOWS = (10,)


def _ekf(scale: float, kind: str = "ekf") -> CalibratorEntry:
    return CalibratorEntry(
        name=f"{kind}[noise x{scale:g}]",
        kind=kind,
        options={
            "drift_length_um_per_sqrt_h": EKF_LENGTH_UM_PER_SQRT_H * scale,
            "drift_angle_deg_per_sqrt_h": EKF_ANGLE_DEG_PER_SQRT_H * scale,
        },
    )


def oracle_grid() -> tuple[CalibratorEntry, ...]:
    """Non-default grid points; with DEFAULT_CLASSICS they are the oracle's candidates."""
    return (
        *(
            CalibratorEntry(name=f"lm[window {w}]", kind="lm", options={"window": w})
            for w in LM_WINDOWS
        ),
        *(
            CalibratorEntry(
                name=f"lm_elastic[window {w}]", kind="lm_elastic", options={"window": w}
            )
            for w in LM_ELASTIC_WINDOWS
        ),
        *(
            CalibratorEntry(
                name=f"iterative_jacobian[gain {g:g}]",
                kind="iterative_jacobian",
                options={"gain": g},
            )
            for g in IJ_GAINS
        ),
        *(_ekf(s) for s in EKF_NOISE_SCALES),
        *(
            CalibratorEntry(
                name=f"ekf_elastic[gate {g:g}]", kind="ekf_elastic", options={"gate": g}
            )
            for g in EKF_ELASTIC_GATES
        ),
        *(_ekf(s, "ekf_elastic") for s in EKF_ELASTIC_NOISE_SCALES),
        *(
            CalibratorEntry(
                name=f"mhe_elastic[gate {g:g}]", kind="mhe_elastic", options={"gate": g}
            )
            for g in MHE_GATES
        ),
        *(
            CalibratorEntry(
                name=f"mhe_elastic[window {w}]", kind="mhe_elastic", options={"window": w}
            )
            for w in MHE_WINDOWS
        ),
    )
