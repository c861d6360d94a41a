"""The window re-solve's robust prior (EkfTuning.robust_prior): soft-L1 weights on the prior,
as lm_elastic's prior rows carry its loss."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.cells.steered_ekf import SteeredEKF
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.bank_selector import BankSelectorCalibrator, shipped_selector

ROOT = Path(__file__).resolve().parents[2]


def _weighted(x: np.ndarray, x_a: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((1, 4, 4))
    Ps = a @ np.swapaxes(a, 1, 2) + np.eye(4)
    filt = SimpleNamespace(mask=mask, r_var=np.array([(20e-6) ** 2]))
    return Ps, SteeredEKF._robust_prior(filt, Ps, x, x_a, np.ones((1, 4)), 60e-6)


def test_at_the_arrival_estimate_the_prior_is_unchanged() -> None:
    x = np.array([[0.3, -1.0, 2.0, 0.5]])
    Ps, Pw = _weighted(x, x.copy(), np.ones((1, 4), bool))
    np.testing.assert_array_equal(Pw, Ps)


def test_a_parameter_far_out_has_its_precision_lowered_as_soft_l1_weighs_it() -> None:
    x_a = np.zeros((1, 4))
    x = np.array([[30.0, 0.0, 0.0, 30.0]])  # 30 prior sigmas out: the prior residual 600 um
    mask = np.array([[True, True, True, False]])
    Ps, Pw = _weighted(x, x_a, mask)
    z = (20e-6 * 30.0 / 60e-6) ** 2
    assert np.isclose(Pw[0, 0, 0], Ps[0, 0, 0] * np.sqrt(1.0 + z))
    assert np.isclose(Pw[0, 0, 1], Ps[0, 0, 1] * (1.0 + z) ** 0.25)
    np.testing.assert_array_equal(Pw[0, 1:3, 1:3], Ps[0, 1:3, 1:3])
    np.testing.assert_array_equal(Pw[0, 3, 1:], Ps[0, 3, 1:])  # a masked-out slot: weight 1


def test_mhe_elastic_with_the_robust_prior_moves_its_estimate_and_still_converges() -> None:
    loaded = load_scenario(ROOT / "scenarios" / "suite" / "static_point_ur5.yaml")
    plain = run_episode(loaded, CalibratorEntry(name="a", kind="mhe_elastic"), 0)
    entry = CalibratorEntry(name="b", kind="mhe_elastic", options={"robust_prior": True})
    robust = run_episode(loaded, entry, 0)
    assert not np.array_equal(plain.trace_mm, robust.trace_mm)
    assert robust.trace_mm[0, -1] < 1.0 and np.isfinite(robust.trace_mm).all()


def test_rl_bank_deploys_the_prior_its_file_was_trained_with(tmp_path: Path) -> None:
    assert BankSelectorCalibrator().robust_prior is True  # the shipped file, version 13
    doc = torch.load(shipped_selector(), weights_only=False)
    del doc["metadata"]["config"]["robust_prior"]  # a file from before the option
    path = tmp_path / "older.pt"
    torch.save(doc, path)
    assert BankSelectorCalibrator(checkpoint=str(path)).robust_prior is False
    assert BankSelectorCalibrator(checkpoint=str(path), robust_prior=True).robust_prior is True
