"""Identifying compliance and backlash beats geometry-only LM when the payload is heavy."""

from fleetcal.cells.scenario_loader import scenario_from_text
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode


def test_elastic_model_beats_geometric_lm_under_5kg(scenario_text):
    text = scenario_text("ur5", iterations=12).replace(
        "{id: r0, model: ur5}", "{id: r0, model: ur5, payload_kg: 5.0}"
    )
    loaded = scenario_from_text(text)
    lm = run_episode(loaded, CalibratorEntry(name="lm", kind="lm"), 0).trace_mm[0]
    el = run_episode(loaded, CalibratorEntry(name="lm_elastic", kind="lm_elastic"), 0).trace_mm[0]
    assert lm[0] == el[0]
    assert el[-1] < 0.8 * lm[-1], (el[-1], lm[-1])
