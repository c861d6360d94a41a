"""The iteration's truth as one compiled call (front_pass) gives bitwise what CellSimulation's
separate steps give: every outcome of whole episodes with faults, payloads, vibration, the
transmission error, the registration's drift and the sensors' lags (and without them), after
the truth objects are looked at and edited, after separate steps in between, and in a pickled
copy."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.calibration_mdp import P_MAX
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation

EVENTS = """disturbances:
  - {type: payload_change, start: 2, payload_kg: 2.5, robots: [r1]}
  - {type: joint_fault, start: 3, joint: 2, offset_deg: 0.1, robots: [r0]}
  - {type: vibration, start: 4, duration: 2, amplitude_um: 30}
  - {type: thermal_ramp, start: 1, delta_K: 4.0}
"""
PLAIN = """effects:
  transmission: {enabled: false}
  bending: {enabled: false}
  registration: {enabled: false}
readings: {temperature_lag_s: 0, air_temperature_lag_s: 0}
"""


def _outcome_bytes(out) -> bytes:
    arrays = [out.validation_truth, out.clearance_m, out.skipped_collision, out.lost_tracker]
    arrays += [
        out.temperature_K,
        out.temperature_reading_K,
        np.array(out.air_temperature_reading_K),
    ]
    arrays += [a for b in (bs for bs in out.batches) for m in b for a in (m.q, m.points)]
    return b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)


def _pair(extra: str, arms: int = 3, iterations: int = 9) -> tuple[CellSimulation, ...]:
    loaded = grid_cell(arms, iterations=iterations, extra=extra)
    fused, separate = CellSimulation(loaded, 2), CellSimulation(loaded, 2)
    separate.front_pass = False
    return fused, separate


@pytest.mark.parametrize("extra", [EVENTS, EVENTS + PLAIN], ids=["every-effect", "plain"])
def test_front_pass_episode_is_the_separate_steps_episode(extra: str) -> None:
    fused, separate = _pair(extra)
    taken = 0
    for _ in range(9):
        assert _outcome_bytes(fused.step()) == _outcome_bytes(separate.step())
        taken += fused._front is not None
    assert taken == 8  # every iteration after the first, through the bindings
    assert separate._front is None
    assert fused.true_parameters().tobytes() == separate.true_parameters().tobytes()


def test_edited_truth_is_read_again_by_the_front_pass() -> None:
    fused, separate = _pair(EVENTS)
    for k in range(7):
        if k == 3:  # an edit between iterations: both read it at the next one
            for sim in (fused, separate):
                sim.truths[1].thermal.motor.value_K += 2.0
                sim.truths[0].wear.offset_drift[2] += 1e-4
        assert _outcome_bytes(fused.step()) == _outcome_bytes(separate.step())


def test_separate_steps_in_between_leave_the_front_pass_current() -> None:
    """The separate steps replace the arrays the front pass's tuples hold (the registration's
    drift, the sensors' lags): a front step after them must read the new ones."""
    fused, separate = _pair(EVENTS)
    separate.front_pass = False
    for k in range(8):
        fused.front_pass = k not in (3, 4)
        assert _outcome_bytes(fused.step()) == _outcome_bytes(separate.step())
    assert (
        fused.registration.translation_m.tobytes() == separate.registration.translation_m.tobytes()
    )
    assert fused.sensors.lagged_K.tobytes() == separate.sensors.lagged_K.tobytes()


def test_pickled_copy_continues_the_same_episode() -> None:
    fused, _ = _pair(EVENTS)
    for _ in range(4):
        fused.step()
    copy = pickle.loads(pickle.dumps(fused))
    assert copy._front is None  # views of the old arrays are not carried over
    for _ in range(4):
        assert _outcome_bytes(copy.step()) == _outcome_bytes(fused.step())


def test_a_reused_vetted_model_takes_the_front_pass_from_iteration_zero() -> None:
    """A reset hands the episode's MuJoCo model to the next one, vetted: its iteration 0
    takes the front pass at once, bitwise the separate steps of a fresh simulation."""
    loaded = grid_cell(2, iterations=6, extra=EVENTS)
    cell = CalibrationCell(loaded)
    cell.reset(0)
    cell.step(np.zeros((2, P_MAX)))
    cell.reset(1)
    assert cell.sim.twin.vetted and cell.sim._front is not None  # iteration 0 took it
    reference = CellSimulation(loaded, 1)
    reference.front_pass = False
    assert _outcome_bytes(cell.outcome) == _outcome_bytes(reference.step())
    for _ in range(4):
        cell.step(np.zeros((2, P_MAX)))
        assert _outcome_bytes(cell.outcome) == _outcome_bytes(reference.step())
