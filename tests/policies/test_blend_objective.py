"""The selector's blend objective: fitted to the error of the softmax's blend of the members
(sqrt(w G w) over the reference's cost), it learns to split its weight between two members
whose errors cancel, which the expected-cost objective cannot see; one-hot weights give the
expected cost back; the recorded products are the members' costs on their diagonal."""

import numpy as np
import pytest
import torch

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.policies.bank_selector import bank_episode
from fleetcal.policies.memory_bank import FEATURE_DIM, N_MEMBERS, REFERENCE
from fleetcal.policies.selector_fit import SelectorConfig, _loss, fit

M = N_MEMBERS


def _opposed(arms: int, seed: int) -> list[tuple]:
    """Arm-episodes where members 0 and 1 each cost the reference's, with opposite errors:
    their even blend is exact. Every other member costs twice the reference."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(arms, 10, FEATURE_DIM)).astype(np.float32)
    e = np.zeros((arms, 10, M, 1, 3))
    e[..., 0] = 2.0
    e[:, :, REFERENCE, 0, 0] = 1.0
    e[:, :, 0, 0, 0], e[:, :, 1, 0, 0] = 1.0, -1.0
    G = np.einsum("akjvc,akivc->akji", e, e).astype(np.float32)
    cost = np.sqrt(np.einsum("akjj->akj", G)).astype(float)
    return [(X, cost, G)]


def test_the_blend_objective_finds_the_cancelling_pair():
    data = _opposed(200, 0)
    blend = SelectorConfig(memory="gru", epochs=30, restarts=1, objective="blend")
    _, _, blend_costs = fit(data, blend)
    _, _, expected_costs = fit([d[:2] for d in data], SelectorConfig(memory="gru", epochs=30))
    assert expected_costs[0] > 0.99  # no single member beats the reference
    assert blend_costs[0] < 0.3  # the even blend of 0 and 1 is exact


def test_one_hot_weights_give_the_expected_cost_back():
    class Fixed(torch.nn.Module):
        def forward(self, x):
            z = torch.full((*x.shape[:-1], M), -1e4)
            z[..., 3] = 0.0
            return z

    C = torch.rand(5, 7, M)
    G = torch.diag_embed(C**2)
    X, mask = torch.zeros(5, 7, FEATURE_DIM), torch.ones(5, 7)
    assert float(_loss(Fixed(), X, C, mask, G)) == pytest.approx(float(C[..., 3].mean()))


def test_recorded_products_hold_the_costs_on_their_diagonal():
    _, cost, G = bank_episode(load_scenario("scenarios/suite/burst_ur5.yaml"), 0, gram=True)
    assert G.shape == (*cost.shape, M)
    assert np.allclose(np.sqrt(np.einsum("akjj->akj", G)), cost, rtol=1e-5)
    assert np.allclose(G, np.swapaxes(G, 2, 3))


def test_blend_needs_the_gru():
    with pytest.raises(ValueError, match="gru"):
        SelectorConfig(memory="mlp", objective="blend")


def test_a_blend_file_is_deployed_at_its_own_softmax(tmp_path):
    """The file records its objective; rl_bank blends a blend-fitted file at temperature 1
    over every member (what it was fitted to), an expected-cost file at the defaults; the
    options override."""
    from fleetcal.policies.bank_selector import (
        DEFAULT_MIXTURE,
        DEFAULT_MIXTURE_RADIUS_MM,
        FITTED_BLEND_MIXTURE,
        BankSelectorCalibrator,
        save_selector,
    )
    from fleetcal.policies.selector_nets import Standardiser, net_for

    st = Standardiser(np.zeros(FEATURE_DIM, np.float32), np.ones(FEATURE_DIM, np.float32))
    paths = {}
    for objective in ("expected", "blend"):
        meta = {"config": {"thermal": True, "objective": objective}}
        paths[objective] = save_selector(net_for("gru", 8), st, tmp_path / f"{objective}.pt", meta)
    blend, expected = (BankSelectorCalibrator(str(paths[k])) for k in ("blend", "expected"))
    assert (blend.mixture, blend.mixture_radius_mm) == (FITTED_BLEND_MIXTURE, None)
    assert (expected.mixture, expected.mixture_radius_mm) == (
        DEFAULT_MIXTURE,
        DEFAULT_MIXTURE_RADIUS_MM,
    )
    override = BankSelectorCalibrator(str(paths["blend"]), mixture=0, mixture_radius_mm=0.1)
    assert (override.mixture, override.mixture_radius_mm) == (0.0, 0.1)
