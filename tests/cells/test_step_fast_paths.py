"""A cell step takes short cuts (readings padded once, contexts as columns, reused validation
transmission error); each must give bitwise what the long way gives."""

from __future__ import annotations

import numpy as np

from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.cell_batch_mdp import observations, pad_batches, padded_readings
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.unmodelled_kernels import encoder_angles, transmission_offsets

FAULT = (
    "disturbances:\n  - {type: joint_fault, start: 4, joint: 2, offset_deg: 0.05, robots: [r1]}\n"
)


def test_fresh_readings_are_the_padded_batches() -> None:
    sim = CellSimulation(grid_cell(3, iterations=10, extra=FAULT), 0)
    for _ in range(10):
        out = sim.step()
        assert out.fresh is not None
        want = pad_batches(out.batches)
        got = padded_readings(out)
        assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want, strict=True))
        assert out.fresh[3].tolist() == [sum(len(b) for b in bs) for bs in out.batches]


def test_context_columns_observe_as_the_context_objects() -> None:
    cell = CalibrationCell(grid_cell(3, iterations=8, extra=FAULT))
    cell.reset(1)
    rng = np.random.default_rng(2)
    for _ in range(6):
        args = (cell.stack, cell.stacked, cell.x, cell.outcome.batches, cell.ewma_mm)
        by_columns = observations(*args, cell.columns, cell.validation_q)
        by_objects = observations(*args, cell.contexts, cell.validation_q)
        for g, w in zip(by_columns, by_objects, strict=True):
            assert g.tobytes() == w.tobytes()
        cell.step(rng.uniform(-0.3, 0.3, (3, 39)))


def test_reused_validation_transmission_error_is_bitwise_the_full_one() -> None:
    sim = CellSimulation(grid_cell(2, iterations=10, extra=FAULT), 0, workspace=None)
    te = sim._te
    assert sim._te_on
    reuses = []
    for k in range(8):
        before = None if sim._te_tail is None else sim._te_tail[0].copy()
        sim.step()
        reuses.append(before is not None and before.tobytes() == sim._te_tail[0].tobytes())
        fault = sim.schedule.at(k).fault_rad
        q = sim._q_template.copy()
        q[:, : sim.n_meas] = np.stack([p.poses_for(k).q for p in sim.programs])
        q_enc = q + fault[:, None, :]
        want = q_enc + transmission_offsets(np.ascontiguousarray(q_enc), *te)
        assert sim._encoder_angles(q, fault).tobytes() == want.tobytes()
    assert any(reuses) and not all(reuses)  # reused, and refilled when the fault moved it


def test_encoder_angles_without_transmission_and_on_one_disabled_arm() -> None:
    rng = np.random.default_rng(3)
    A, S, N, H = 3, 8, 5, 2
    q, fault = rng.normal(size=(A, S, 6)), rng.normal(size=(A, 6)) * 1e-3
    q[0, 6, 2] = -0.0 - fault[0, 2]  # a -0.0 sum: + 0.0 makes it +0.0, as numpy's add does
    te = (np.array([1.0, 2.0]), rng.normal(size=(A, 6, H)) * 1e-4, rng.normal(size=(A, 6, H)))
    enabled = np.array([True, False, True])
    tail = (np.empty((A, S - N, 6)), np.empty((A, S - N, 6)))
    q_enc = q + fault[:, None, :]
    want = q_enc + transmission_offsets(q_enc, *te, enabled)
    for known in (False, True):
        got, reused = encoder_angles(q, fault, N, *tail, known, *te, enabled)
        assert reused == known and got.tobytes() == want.tobytes()


def test_cyclic_gather_gives_each_programs_poses() -> None:
    sim = CellSimulation(grid_cell(3, iterations=10), 0, workspace=None)
    A, N, S = sim.n_arms, sim.n_meas, sim.twin.slots
    for k in (0, 1, 2, 3, 7, 26, 27, 1000):  # the grid's 27 poses wrap
        q, payload = np.zeros((A, S, 6)), np.zeros((A, S))
        assert sim._measured_poses(k, q, payload) == (None, None)
        want = np.stack([p.poses_for(k).q for p in sim.programs])
        assert q[:, :N].tobytes() == want.tobytes()
        assert not q[:, N:].any()  # the validation slots are not touched


def test_columns_with_nothing_measured_and_far_clearance_observe_as_the_objects() -> None:
    cell = CalibrationCell(grid_cell(3, iterations=8))
    cell.reset(0)
    q, p, w = padded_readings(cell.outcome)
    w = w.copy()
    w[1] = 0.0  # arm 1 delivered nothing: its RMS is NaN, its EWMA carries on
    cols = cell.columns
    clearance = np.array([np.inf, 5.0, np.nan])
    cols = type(cols)(**{**cols.__dict__, "clearance_m": clearance})
    args = (cell.stack, cell.stacked, cell.x, cell.outcome.batches, cell.ewma_mm)
    by_columns = observations(*args, cols, cell.validation_q, (q, p, w))
    by_objects = observations(*args, cols.contexts(), cell.validation_q, (q, p, w))
    assert np.isnan(by_columns[1][1])
    for g, want in zip(by_columns, by_objects, strict=True):
        assert g.tobytes() == want.tobytes()
