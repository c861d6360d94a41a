"""rl_bank's sixth member on the real twin: it recovers a step fault on the update the fault
arrives and holds it, where every filter member needs several updates; it leaves a burst
alone (no hold); rl_bank reports it through the fault and only then."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.metrics import RECOVERY_TOL_MM
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.bank_selector import BankSelectorCalibrator, bank_episode
from fleetcal.policies.memory_bank import REFERENCE, REFIT, SelectorBank
from fleetcal.policies.offset_refit import HOLD, SHIELD
from fleetcal.policies.problem import problem_for

SUITE = Path("scenarios/suite")


def test_refit_recovers_a_step_fault_at_once():
    _, cost = bank_episode(load_scenario(SUITE / "joint_fault_ur5.yaml"), 0)
    after = cost[0, 20:24]  # the fault arrives with iteration 20's batch
    assert after[0, REFERENCE] > 0.4 and after[:, :REFIT].min(axis=1)[0] > 0.3
    assert after[:, REFIT].max() < 0.1  # back at the pre-fault level, and held
    assert after[:, REFIT].max() < 2 * cost[0, 19, REFERENCE]


@pytest.mark.parametrize("name", ["burst_irb120.yaml", "workspace_grid_ur5.yaml"])
def test_no_hold_without_a_step(name):
    loaded = load_scenario(SUITE / name)
    sim = CellSimulation(loaded, 0)
    cal = SelectorBank()
    cal.reset(problem_for(sim, 0))
    holds = []
    for _ in range(loaded.scenario.iterations):
        out = sim.step()
        cal.update(out.batches[0], contexts_for(sim, out)[0])
        holds.append(cal.refit.hold)
    assert max(holds) == 0, f"held at {np.flatnonzero(holds)} (hold {HOLD})"


@pytest.mark.parametrize(
    ("name", "fault"), [("joint_fault_ur5.yaml", 20), ("burst_ur5.yaml", None)]
)
def test_rl_bank_reports_the_refit_through_a_fault(name, fault):
    """The shield reports the refit on the fault's update and the SHIELD - 1 after it, and
    never fires without a step (the selector may report the refit elsewhere on its own)."""
    loaded = load_scenario(SUITE / name)
    sim = CellSimulation(loaded, 0)
    cal = BankSelectorCalibrator()
    cal.reset(problem_for(sim, 0))
    chosen, shielded = [], []
    for _ in range(loaded.scenario.iterations):
        out = sim.step()
        cal.update(out.batches[0], contexts_for(sim, out)[0])
        chosen.append(cal.chosen)
        shielded.append(cal.refit.shielding)
    expected = [] if fault is None else list(range(fault, fault + SHIELD))
    assert [k for k, s in enumerate(shielded) if s] == expected
    assert all(chosen[k] == REFIT for k in expected)
    if fault is not None:
        assert REFIT not in chosen[:fault]


def test_shielded_classic_is_mhe_bank_until_the_fault():
    """mhe_bank with fault_shield reports what mhe_bank reports until the fault, then the
    refit for SHIELD updates, back within the recovery tolerance on the fault's own update."""
    loaded = load_scenario(SUITE / "joint_fault_ur5.yaml")
    traces = {}
    for name, options in (("plain", {}), ("shield", {"fault_shield": True})):
        entry = CalibratorEntry(name=name, kind="mhe_bank", options=options)
        traces[name] = run_episode(loaded, entry, 0).trace_mm[0, 1:]
    plain, shield = traces["plain"], traces["shield"]
    assert np.array_equal(plain[:20], shield[:20])
    assert shield[20] <= shield[19] + RECOVERY_TOL_MM < plain[20]
