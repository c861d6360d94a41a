"""rl_bank's mixture report: the members blended under the selector's softmax, over those
whose predictions of the batch lie near the top member's. On the real twin its validation
error is never above the weights' mean of the members' errors (the triangle inequality: a
blend of predictions is at most its parts' weighted error), the reported estimate is the
weights' blend, the fault shield still reports the refit alone, and temperature 0 is the
top member."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.cell_sim import CellSimulation
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.iteration_context import contexts_for
from fleetcal.cells.metrics import e_rms_mm
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.policies.bank_selector import BankSelectorCalibrator, blend_weights
from fleetcal.policies.problem import problem_for

SUITE = Path("scenarios/suite")


def _episode(name: str, mixture: float, iterations: int = 30):
    """(calibrator, per-update records) of suite validation episode 0 on arm 0."""
    loaded = load_scenario(SUITE / name)
    sim = CellSimulation(loaded, 0)
    cal = BankSelectorCalibrator(mixture=mixture)
    cal.reset(problem_for(sim, 0))
    records = []
    for _ in range(iterations):
        out = sim.step()
        ctx = contexts_for(sim, out)[0]
        x = cal.update(out.batches[0], ctx)
        payload = float(out.payload_declared_kg[0])
        q, truth = sim.validation_q[0], out.validation_truth[0]
        members = [e_rms_mm(truth, cal.predict_member(j, q, payload)) for j in range(cal.members)]
        weights = None if cal.weights is None else cal.weights.copy()
        records.append((x, e_rms_mm(truth, cal.predict(q, payload)), members, weights, cal.chosen))
    return cal, records


def test_the_blend_is_never_worse_than_its_weighted_parts():
    cal, records = _episode("component_wear_ur5.yaml", mixture=2.0)
    blended = 0
    for _, err, members, weights, _ in records:
        assert weights is not None
        assert weights.sum() == pytest.approx(1.0) and weights.min() >= 0.0
        assert err <= float(weights @ members) + 1e-9
        blended += int(weights.max() < 0.99)
    assert blended > len(records) // 2  # a real blend, not the top member in disguise
    x, *_ = records[-1]
    weights = records[-1][3]
    assert np.allclose(x, cal.compensation.report(weights @ cal.estimates()))


def test_temperature_zero_is_the_top_member():
    _, top = _episode("burst_ur5.yaml", mixture=0.0, iterations=12)
    for _, err, members, weights, chosen in top:
        assert weights is None
        assert err == members[chosen]


def test_the_shield_reports_the_refit_alone():
    cal, records = _episode("joint_fault_ur5.yaml", mixture=2.0)
    shielded = [r for r in records if r[3] is None]
    assert len(shielded) == 10  # updates 20-29: offset_refit.SHIELD
    assert all(chosen == cal.refit_member for *_, chosen in shielded)


def test_a_member_thrown_far_gets_no_weight():
    """Plain data: three members' predictions of a 4-point batch, the third 0.5 mm off."""
    base = np.zeros((4, 3))
    predictions = np.stack([base, base + 0.05e-3, base + 0.5e-3])
    logits = np.array([1.0, 0.5, 0.0])
    w = blend_weights(logits, 2.0, predictions, radius_mm=0.2)
    assert w[2] == 0.0 and w.sum() == pytest.approx(1.0)
    assert w[0] / w[1] == pytest.approx(np.exp(0.25))
    assert np.allclose(
        blend_weights(logits, 2.0, None, 0.2), np.exp(logits / 2) / np.exp(logits / 2).sum()
    )


@pytest.mark.parametrize("options", [{"mixture": -1.0}, {"mixture_radius_mm": 0.0}])
def test_bad_blend_options_are_refused(options):
    with pytest.raises(ConfigError, match=r"mixture"):
        BankSelectorCalibrator(**options)
