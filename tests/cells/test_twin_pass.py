"""The twin's pass as one compiled call, MuJoCo called from the kernel, gives bitwise what
its Python steps give: every tool point, with payloads, motion, compliance and bending."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells import mujoco_calls
from fleetcal.cells.bending import bending_ids
from fleetcal.cells.cell_layouts import grid_cell
from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.scenario_loader import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
PAYLOAD = "disturbances:\n  - {type: payload_change, start: 2, payload_kg: 2.5, robots: [r2]}\n"


def _outcome_bytes(out) -> bytes:
    arrays = [out.validation_truth, out.clearance_m, out.skipped_collision, out.lost_tracker]
    arrays += [b.points for bs in out.batches for b in bs]
    return b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the wheel layout is Linux's")
def test_mujoco_library_is_found_so_the_compiled_pass_runs() -> None:
    assert mujoco_calls.FUNCTIONS is not None
    assert (mujoco_calls.FUNCTIONS != 0).all()


@pytest.mark.parametrize(
    "loaded",
    [
        pytest.param(lambda: grid_cell(3, iterations=8, extra=PAYLOAD), id="grid-payload"),
        pytest.param(lambda: load_scenario(SCENARIOS / "dynamic_trajectory_ur5.yaml"), id="moving"),
    ],
)
def test_compiled_episode_is_the_python_episode(loaded) -> None:
    scenario = loaded()
    compiled, python = CellSimulation(scenario, 1), CellSimulation(scenario, 1)
    python.compiled_twin = False
    for _ in range(min(scenario.scenario.iterations, 8)):
        assert _outcome_bytes(compiled.step()) == _outcome_bytes(python.step())
    for got, want in zip(compiled.extrapolation_truth(), python.extrapolation_truth(), strict=True):
        assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("bends", [False, True])
@pytest.mark.parametrize("compliant", [False, True])
def test_compiled_pass_is_the_python_steps(moving: bool, bends: bool, compliant: bool) -> None:
    sim = CellSimulation(grid_cell(2, iterations=4), 0, workspace=None)
    sim.step()
    tw = sim.twin
    rng = np.random.default_rng(7)
    shape = (2, tw.slots, 6)
    q = rng.uniform(-2.5, 2.5, shape)
    masses = rng.uniform(0.0, 4.0, shape[:2])
    qvel, qacc = (rng.normal(0, 1, shape), rng.normal(0, 3, shape)) if moving else (None, None)
    on = np.array([compliant, True])
    compliance = (sim._stiffness, sim._breaks, sim._stack.band + 1e-4, on, on)
    ei = np.full((2, 6), 2e5)
    bending = (bending_ids(tw.body_ids, tw.payload_ids), ei, np.ones(2)) if bends else None
    args = (masses, q, qvel, qacc, compliance, bending)
    want = tw.deflected_tool_positions(*args, compiled=False)
    torque = tw._torque.copy()
    got = tw.deflected_tool_positions(*args)
    assert got.tobytes() == want.tobytes()
    assert tw._torque.tobytes() == torque.tobytes()
    if bends:  # the bending is there to compare: the pass without it lands elsewhere
        rigid = tw.deflected_tool_positions(*args[:-1], None)
        assert np.abs(rigid - got).max() > 1e-9


def _twin_and_args():
    """A twin that has made no pass yet, angles for it and its arms' compliance."""
    sim = CellSimulation(grid_cell(2, iterations=4), 0, workspace=None)
    tw = sim.twin
    q = np.random.default_rng(3).uniform(-2.0, 2.0, (2, tw.slots, 6))
    on = np.ones(2, dtype=bool)
    return tw, q, (sim._stiffness, sim._breaks, sim._stack.band, on, on)


def test_one_mass_per_arm_is_every_slot_s_mass_on_both_paths() -> None:
    tw, q, compliance = _twin_and_args()
    per_arm = np.array([1.5, 0.25])
    want = tw.deflected_tool_positions(per_arm, q, None, None, compliance, None, compiled=False)
    got = tw.deflected_tool_positions(per_arm, q, None, None, compliance, None)
    assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("which", ["q_enc", "masses", "qvel", "qacc"])
def test_a_wrong_shape_is_refused_before_the_kernel(which: str) -> None:
    tw, q, compliance = _twin_and_args()
    masses, qvel, qacc = np.ones(q.shape[:2]), np.zeros(q.shape), np.zeros(q.shape)
    short = {"q_enc": q[:, :3], "masses": masses[:, :3], "qvel": qvel[:, :3], "qacc": qacc[:1]}
    args = {"masses": masses, "q_enc": q, "qvel": qvel, "qacc": qacc, which: short[which]}
    tw.deflected_tool_positions(np.ones(2), q, None, None, compliance, None)  # vetted
    with pytest.raises(ValueError, match="twin pass: angles, masses"):
        tw.deflected_tool_positions(**args, compliance=compliance, bending=None)


def test_a_broken_model_is_an_exception_on_the_first_pass(tmp_path, monkeypatch) -> None:
    """MuJoCo's errors reach Python only through the bindings: a twin's first pass goes
    through them, so a model MuJoCo refuses raises instead of ending the process."""
    import mujoco

    monkeypatch.chdir(tmp_path)  # MuJoCo logs the error to MUJOCO_LOG.TXT in the cwd

    tw, q, compliance = _twin_and_args()
    assert not tw._vetted
    tw.model.jnt_type[0] = 77
    with pytest.raises(mujoco.FatalError):
        tw.deflected_tool_positions(np.ones(2), q, None, None, compliance, None)
    assert not tw._vetted
