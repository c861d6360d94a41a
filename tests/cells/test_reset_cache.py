"""Resets reuse what does not depend on the episode (the layout's compiled MuJoCo model, the
pose libraries) and give bitwise the episodes a from-scratch build gives."""

from __future__ import annotations

import numpy as np

from fleetcal.cells import (
    cell_parts,
    cell_sim,
    extrapolation_poses,
    pose_library,
    truth,
    twin_model,
)
from fleetcal.cells.calibration_cell import CalibrationCell
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.twin_model import TwinModel


def _episode(cell: CalibrationCell, episode: int, steps: int = 6) -> list[np.ndarray]:
    out = [cell.reset(episode).copy(), cell.state().copy()]
    rng = np.random.default_rng(episode)
    for _ in range(steps):
        obs, rew, _, _, infos = cell.step(rng.uniform(-0.3, 0.3, (cell.n_agents, 39)))
        out += [obs.copy(), rew.copy(), cell.state().copy()]
        out.append(np.array([[i["e_rms_mm"], i["clearance_m"], i["delivered"]] for i in infos]))
    out.append(cell.trace_mm)
    return out


def test_cached_reset_equals_a_build_from_scratch_bitwise() -> None:
    loaded = grid_cell(3, iterations=10, program="trajectory")  # every pose new: cold FCL
    warm = CalibrationCell(loaded)
    for episode in (0, 1):
        _episode(warm, episode)  # layout compiled, FCL memo filled, episode 1 just played
    for episode in (1, 2, 1):
        cold = CalibrationCell(loaded)  # own FCL world, empty memo, everything built anew
        twin_model._compiled_layouts.clear()
        twin_model._spares.clear()
        pose_library.clear()
        extrapolation_poses.clear()
        truth.clear()
        want = _episode(cold, episode)
        got = _episode(warm, episode)
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert g.tobytes() == w.tobytes()


def test_extrapolation_poses_drawn_late_move_nothing() -> None:
    """A simulation draws its extrapolation poses when first asked (an env never asks): asked
    before the first step or after the last, they and every iteration are the same."""
    loaded = grid_cell(3, iterations=6)
    early, late = cell_sim.CellSimulation(loaded, 4), cell_sim.CellSimulation(loaded, 4)
    first = [q.copy() for q in early.extrapolation_q]
    assert sum(len(q) for q in first) > 0
    for _ in range(6):
        a, b = early.step(), late.step()
        assert a.validation_truth.tobytes() == b.validation_truth.tobytes()
        for ba, bb in zip(a.batches, b.batches, strict=True):
            assert [x.points.tobytes() for x in ba] == [x.points.tobytes() for x in bb]
    assert [q.tobytes() for q in late.extrapolation_q] == [q.tobytes() for q in first]
    assert [t.tobytes() for t in late.extrapolation_truth()] == [
        t.tobytes() for t in early.extrapolation_truth()
    ]


def test_truths_share_no_arrays() -> None:
    """What a draw keeps per robot and section is read-only or copied: editing one arm's
    truth leaves the others', and the next draw's, as they were."""
    sim = cell_sim.CellSimulation(grid_cell(2), 0)
    a, b = sim.truths
    before = b.bending.ei.copy()
    a.bending.ei[:] = 1.0
    a.x_geometric[:] = 0.0
    assert b.bending.ei.tobytes() == before.tobytes()
    again = cell_sim.CellSimulation(grid_cell(2), 0).truths
    assert again[0].bending.ei.tobytes() == before.tobytes()  # both arms are UR5s
    assert np.any(again[0].x_geometric != 0.0)


def test_twins_of_one_layout_share_no_state() -> None:
    loaded = grid_cell(2)
    arms = list(loaded.arms)
    a, b = TwinModel(arms, 3), TwinModel(arms, 3)
    assert a.model is not b.model
    q = np.random.default_rng(0).uniform(-1, 1, (2, 3, 6))
    before = b.tool_positions(q)
    x = np.zeros((2, 39))
    x[:, 30] = 0.01  # base moved 1 cm in x
    a.set_geometry_all(x, np.ones(2))
    a.set_payloads(np.full(2, 3.0))
    np.testing.assert_allclose(
        a.tool_positions(q) - before, np.broadcast_to([0.01, 0, 0], (*q.shape[:2], 3)), atol=1e-12
    )
    assert b.tool_positions(q).tobytes() == before.tobytes()
    assert np.all(b.model.body_mass[b.payload_ids] < 1e-5)


def test_cells_on_other_bases_share_one_model_and_give_the_same_episodes() -> None:
    near, far = grid_cell(2, spacing_m=1.3, iterations=6), grid_cell(2, spacing_m=1.7, iterations=6)

    def play() -> list[np.ndarray]:
        cell = CalibrationCell(far)
        out = _episode(cell, 0)
        return [*out, *cell.sim.extrapolation_truth(), cell.sim.iso_cycles(2)]

    twin_model._compiled_layouts.clear()
    twin_model._spares.clear()
    want = play()  # the layout compiled on far's own bases
    twin_model._compiled_layouts.clear()
    twin_model._spares.clear()
    _episode(CalibrationCell(near), 0)  # compiled on near's bases
    compiled = len(twin_model._compiled_layouts)
    got = play()  # far's twin takes near's model
    assert len(twin_model._compiled_layouts) == compiled
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g.tobytes() == w.tobytes()


def test_spare_replicas_change_no_result(monkeypatch) -> None:
    """The twin rounds its replicas per arm up (cell_parts.twin_slots); the spare ones must not
    touch any result."""
    loaded = grid_cell(2, iterations=6, per_iteration=3, validation=6)
    runs = []
    for step in (1, 4, 8):
        monkeypatch.setattr(cell_parts, "SLOT_STEP", step)
        twin_model._compiled_layouts.clear()
        twin_model._spares.clear()
        cell = CalibrationCell(loaded)
        out = _episode(cell, 0)
        runs.append((cell.sim.twin.slots, [*out, *cell.sim.extrapolation_truth()]))
    assert [s for s, _ in runs] == [9, 12, 16]
    for _, out in runs[1:]:
        assert [v.tobytes() for v in out] == [v.tobytes() for v in runs[0][1]]
