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
