"""Thermal compensation: the length shift is the twin's thermal growth, points taken back to
the reference temperature are the reference model's, and on the real twin through a ramp a
compensated filter beats the same filter without it, and equals it where nothing heats."""

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.calibration_mdp import IterationContext
from fleetcal.cells.cell_sim import MeasurementBatch
from fleetcal.cells.kinematics import ArmGeometry, chain, tool_positions
from fleetcal.cells.robot import load_robot
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.suite import suite_episode
from fleetcal.policies.thermal_compensation import (
    ALUMINIUM_PER_K,
    STEEL_PER_K,
    ThermalCompensation,
    nominal_lengths,
)

SUITE = Path("scenarios/suite")


@pytest.fixture
def arm() -> tuple[ArmGeometry, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    geom = ArmGeometry.mounted(load_robot("ur5"), (0.2, -0.1, 0.0), (0.0, 0.0, 30.0))
    x = rng.normal(0.0, 1e-4, 39)
    q = rng.uniform(-2.0, 2.0, (8, 6))
    return geom, x, q


def test_the_shift_is_the_twins_thermal_growth(arm):
    """Nominal lengths grown by s are the error slots shifted by (s - 1) n, to rounding."""
    geom, x, q = arm
    s = 1.0 + ALUMINIUM_PER_K * 12.0
    grown = chain(geom, x[None], q[None], length_scale=s).point[0]
    shifted = tool_positions(geom, x + (s - 1.0) * nominal_lengths(geom), q)[0]
    assert np.abs(grown - shifted).max() < 1e-12
    assert np.abs(grown - tool_positions(geom, x, q)[0]).max() > 5e-5  # and it is not small


def test_points_go_back_to_the_reference_model(arm):
    geom, x, q = arm
    comp = ThermalCompensation(geom, tracker_height_m=1.4)
    ctx = IterationContext(iteration=5, horizon=40, temperature_change_K=9.0, air_temperature_K=7.0)
    comp.observe(ctx)
    read = tool_positions(geom, x + comp.shift(), q)[0]
    read[:, 2] += STEEL_PER_K * 1.4 * 7.0  # the stand lifts the tracker's frame
    back = comp.to_reference([MeasurementBatch(5, q, read)], x)[0].points
    assert np.abs(back - tool_positions(geom, x, q)[0]).max() < 1e-8  # first order: nm
    assert np.allclose(comp.report(x), x + comp.shift())


def test_a_delayed_batch_goes_back_at_its_own_readings(arm):
    geom, x, q = arm
    comp = ThermalCompensation(geom)
    comp.observe(IterationContext(iteration=3, horizon=40, temperature_change_K=2.0))
    comp.observe(IterationContext(iteration=4, horizon=40, temperature_change_K=8.0))
    read = tool_positions(geom, x + comp.shift(comp._by_iteration[3]), q)[0]
    back = comp.to_reference([MeasurementBatch(3, q, read)], x)[0].points
    assert np.abs(back - tool_positions(geom, x, q)[0]).max() < 1e-8


def _e_t(name: str, kind: str, thermal: bool, seed: int) -> np.ndarray:
    entry = CalibratorEntry(name=kind, kind=kind, options={"thermal": thermal})
    res = run_episode(load_scenario(SUITE / name), entry, suite_episode(seed))
    return np.asarray(res.trace_mm)[0]


@pytest.mark.parametrize("kind", ["mhe_elastic", "mhe_bank"])
def test_compensation_pays_through_a_thermal_ramp(kind):
    """The +10 K ramp from iteration 10: after it the compensated filter's validation error
    is lower on both seeds (measured: 0.82x for mhe_elastic over 10 suite seeds)."""
    for seed in (0, 1):
        on = _e_t("thermal_ramp_ur5.yaml", kind, True, seed)[20:].mean()
        off = _e_t("thermal_ramp_ur5.yaml", kind, False, seed)[20:].mean()
        assert on < 0.92 * off, (seed, on, off)


def test_compensation_costs_nothing_without_heat():
    """On the static grid (the motors' warm-up only) the two stay within a few per cent."""
    on = _e_t("workspace_grid_ur5.yaml", "mhe_elastic", True, 0)
    off = _e_t("workspace_grid_ur5.yaml", "mhe_elastic", False, 0)
    assert abs(on[5:].mean() / off[5:].mean() - 1.0) < 0.05


def test_rl_bank_deploys_the_bank_its_file_was_trained_on(tmp_path):
    """The shipped selector was trained on compensated members and says so; a file that
    does not say (before version 10) gets the uncompensated bank; the option overrides."""
    import torch

    from fleetcal.policies.bank_selector import BankSelectorCalibrator, shipped_selector

    assert BankSelectorCalibrator().thermal is True
    data = torch.load(shipped_selector(), weights_only=False)
    data["metadata"]["config"].pop("thermal")
    old = tmp_path / "old_selector.pt"
    torch.save(data, old)
    assert BankSelectorCalibrator(checkpoint=str(old)).thermal is False
    assert BankSelectorCalibrator(checkpoint=str(old), thermal=True).thermal is True
