"""The learned bank selector: the fit on plain data, the checkpoint, and the same features
and choices in training (bank_episode) and deployed (`rl_bank` in a cell, neighbours included)."""

import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import run_episode
from fleetcal.policies.bank_selector import (
    FORMAT,
    NumpyRecurrentSelector,
    NumpySelector,
    SelectorConfig,
    Standardiser,
    bank_episode,
    expected_cost,
    fit,
    load_selector,
    read_selector,
    save_selector,
    selector_net,
    shipped_selector,
)
from fleetcal.policies.memory_bank import FEATURE_DIM, N_MEMBERS, REFERENCE, SCORE_FEATURE_DIM
from fleetcal.policies.selector_fit import SELECTOR_REGIMES, padded
from fleetcal.policies.selector_nets import RecurrentSelectorNet, net_for

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))
M = N_MEMBERS


def _synthetic(n: int, seed: int) -> list[tuple]:
    """Feature 0 says which member is cheap (one of members 0 and 3)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(1, n, FEATURE_DIM)).astype(np.float32)
    cost = np.ones((1, n, M))
    cheap = np.where(X[0, :, 0] > 0, 0, 3)
    cost[0, np.arange(n), cheap] = 0.5
    return [(X, cost)]


def test_fit_learns_which_member_is_cheap():
    data = _synthetic(4000, 0)
    cfg = SelectorConfig(memory="mlp", epochs=20, seed=0, restarts=2)
    net, standardiser, costs = fit(data, cfg)
    assert len(costs) == 2 and min(costs) < 0.6  # picking the reference always costs 1.0
    X_all = torch.from_numpy(standardiser.apply(data[0][0][0]))
    C_all = torch.tensor(data[0][1][0], dtype=torch.float32)
    assert expected_cost(net, X_all, C_all) == pytest.approx(min(costs))  # the best restart
    X, cost = _synthetic(500, 1)[0]
    sel = NumpySelector(net.state_dict(), standardiser)
    picked = sel.scores(X[0]).argmax(1)
    assert np.mean(cost[0, np.arange(500), picked]) < 0.55


def test_cost_clip_decides_whether_rare_spikes_count():
    """Member 0 costs 0.6 of the reference, but 20x on one update in 20 that no feature
    foretells (a burst on an ungated member): clipped at 5 it looks cheaper than the
    reference (0.82), counted in full it is dearer (1.57)."""
    rng = np.random.default_rng(0)
    n = 4000
    X = rng.normal(size=(1, n, FEATURE_DIM)).astype(np.float32)
    cost = np.full((1, n, M), 2.0)
    cost[0, :, REFERENCE] = 1.0
    cost[0, :, 0] = np.where(rng.random(n) < 0.05, 20.0, 0.6)
    picks = {}
    for clip in (5.0, 20.0):
        cfg = SelectorConfig(memory="mlp", epochs=10, restarts=1, cost_clip=clip)
        net, st, _ = fit([(X, cost)], cfg)
        picks[clip] = np.bincount(NumpySelector(net.state_dict(), st).scores(X[0]).argmax(1))
    assert picks[5.0].argmax() == 0
    assert picks[20.0].argmax() == REFERENCE


def _remembered(arms: int, seed: int) -> list[tuple]:
    """Arm-episodes of 12 updates whose cheap member (0 or 3) only the first update's
    feature 0 tells; later updates' features are noise: only a net with memory can pick."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(arms, 12, FEATURE_DIM)).astype(np.float32)
    cost = np.ones((arms, 12, M))
    cheap = np.where(X[:, 0, 0] > 0, 0, 3)
    cost[np.arange(arms), :, cheap] = 0.5
    return [(X, cost)]


def test_gru_fit_remembers_what_an_mlp_cannot():
    data = _remembered(400, 0)
    gru, st_g, costs_g = fit(data, SelectorConfig(memory="gru", epochs=40, restarts=1))
    _, _, costs_m = fit(data, SelectorConfig(memory="mlp", epochs=40, restarts=1))
    assert isinstance(gru, RecurrentSelectorNet)
    assert costs_m[0] > 0.68  # no better than a coin from update 2 on
    assert costs_g[0] < 0.62
    X, cost = _remembered(100, 1)[0]
    sel = NumpyRecurrentSelector(gru.state_dict(), st_g)
    picked = np.stack([sel.scores(x).argmax(1) for x in X])
    assert np.mean(np.take_along_axis(cost, picked[..., None], 2)) < 0.62


@pytest.mark.parametrize("memory", ["mlp", "gru"])
def test_restarts_in_worker_processes_give_the_same_net(memory):
    data = _remembered(40, 0)
    cfg = SelectorConfig(memory=memory, epochs=2, restarts=2, workers=1)
    one, _, costs_one = fit(data, cfg)
    two, _, costs_two = fit(data, replace(cfg, workers=2))
    assert costs_one == costs_two
    assert all(torch.equal(v, two.state_dict()[k]) for k, v in one.state_dict().items())


def test_numpy_gru_steps_as_the_torch_net():
    torch.manual_seed(0)
    net = RecurrentSelectorNet(16)
    st = _standardiser(1)
    X = np.random.default_rng(2).normal(size=(3, 9, FEATURE_DIM)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(st.apply(X))).numpy()
    sel = NumpyRecurrentSelector(net.state_dict(), st)
    for a in range(3):  # one arm at a time from reset, as rl_bank steps it
        np.testing.assert_allclose(sel.scores(X[a]), ref[a], atol=2e-5)
    sel.reset()
    batched = np.stack([sel.step(X[:, k]) for k in range(9)], 1)  # arms side by side
    np.testing.assert_allclose(batched, ref, atol=2e-5)


def test_padded_masks_each_arm_episode_to_its_length():
    short = (np.ones((2, 3, FEATURE_DIM), np.float32), np.ones((2, 3, M)))
    long = (np.zeros((1, 5, FEATURE_DIM), np.float32), np.full((1, 5, M), 2.0))
    X, C, mask = padded([short, long], _standardiser(0))
    assert X.shape == (3, 5, FEATURE_DIM) and C.shape == (3, 5, M)
    assert mask.sum(1).tolist() == [3.0, 3.0, 5.0]
    assert float(C[:2, 3:].abs().sum()) == 0.0 and float(C[2].min()) == 1.0


def _standardiser(seed: int) -> Standardiser:
    rng = np.random.default_rng(seed)
    mean = rng.normal(size=FEATURE_DIM).astype(np.float32)
    return Standardiser(mean, rng.uniform(0.5, 2.0, FEATURE_DIM).astype(np.float32))


def test_checkpoint_round_trip_and_errors(tmp_path):
    net = selector_net(16)
    st = _standardiser(0)
    path = save_selector(net, st, tmp_path / "s.pt", {"note": "test"})
    sel, meta = load_selector(path)
    x = np.random.default_rng(0).normal(size=(5, FEATURE_DIM)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.tensor((x - st.mean) / st.std)).numpy()
    assert np.allclose(sel.scores(x), ref, atol=1e-5) and meta == {"note": "test"}
    with pytest.raises(FileNotFoundError, match="train-bank"):
        load_selector(tmp_path / "missing.pt")
    torch.save({"format": "other"}, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match=f"bad.pt: not a fleetcal bank selector.*{FORMAT}"):
        load_selector(tmp_path / "bad.pt")
    data = torch.load(path, weights_only=True)
    data["feature_dim"] = FEATURE_DIM + 1
    torch.save(data, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="retrain it"):
        load_selector(tmp_path / "old.pt")


@pytest.fixture(scope="module")
def shared_cell_episode():
    loaded = load_scenario("scenarios/suite/shared_disturbance_cell.yaml")
    return loaded, bank_episode(loaded, 0)


@pytest.mark.parametrize("memory", ["mlp", "gru"])
def test_deployed_choices_are_the_trained_features_choices(tmp_path, shared_cell_episode, memory):
    """rl_bank in a 3-arm cell reports, at every update, the member its selector picks from
    bank_episode's features: training and deployment see the same inputs (and each arm's
    GRU its own state). The fault shield is off here (it overrides the selector on the
    faulted arm; tests/policies/test_offset_refit.py checks it), and the report is the top
    member's (`mixture: 0`; the blend: tests/policies/test_selector_mixture.py)."""
    loaded, (X, cost) = shared_cell_episode
    torch.manual_seed(3)
    net = net_for(memory, 16)  # a random net on inputs at the episode's own scale
    standardiser = Standardiser.of(torch.from_numpy(X.reshape(-1, FEATURE_DIM)))
    # bank_episode's bank is thermally compensated, as the file says (rl_bank reads it)
    path = save_selector(net, standardiser, tmp_path / "s.pt", {"config": {"thermal": True}})
    sel, _ = load_selector(path)
    assert read_selector(path)["memory"] == memory
    picked = np.stack([sel.scores(x).argmax(1) for x in X])
    assert len(set(picked.ravel())) > 1, "the random selector should pick several members"
    assert X[:, :, SCORE_FEATURE_DIM - 1].all(), "every arm of the cell sees its neighbours"
    expected = np.take_along_axis(cost, picked[..., None], 2)[..., 0]
    options = {"checkpoint": str(path), "fault_shield": False, "mixture": 0}
    entry = CalibratorEntry(name="rl_bank", kind="rl_bank", options=options)
    res = run_episode(loaded, entry, 0)
    assert np.array_equal(res.trace_mm[:, 1:], expected)


def test_train_bank_command(tmp_path):
    out = tmp_path / "sel.pt"
    cmd = [FLEETCAL, "train-bank", "--episodes", "2", "--workers", "1", "--epochs", "1"]
    proc = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stdout
    _, meta = load_selector(out)
    assert meta["config"]["episodes"] == 2 and meta["rows"] > 0
    assert meta["world_regimes"] == SELECTOR_REGIMES  # every period the suite runs
    bad = subprocess.run(
        [FLEETCAL, "train-bank", "--episodes", "0"], capture_output=True, text=True
    )
    assert bad.returncode == 2
    assert bad.stderr.strip().count("\n") == 0 and "--episodes" in bad.stderr


def test_train_bank_regimes_file(tmp_path):
    """Overrides reach the training worlds' ranges; a bad key names the file and the key."""
    good = tmp_path / "ranges.yaml"
    good.write_text("p_production_path: 0.5\nperiods_s: [60, 300]\n")
    out = tmp_path / "sel.pt"
    cmd = [FLEETCAL, "train-bank", "--episodes", "1", "--workers", "1", "--epochs", "1"]
    cmd += ["--restarts", "1", "--memory", "mlp", "--out", str(out)]
    proc = subprocess.run([*cmd, "--regimes", str(good)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert read_selector(out)["memory"] == "mlp"
    assert load_selector(out)[1]["config"]["regimes"] == {
        "p_production_path": 0.5,
        "periods_s": [60, 300],
    }
    assert load_selector(out)[1]["world_regimes"]["periods_s"] == [60, 300]
    bad = tmp_path / "bad.yaml"
    bad.write_text("p_productoin_path: 0.5\n")
    proc = subprocess.run([*cmd, "--regimes", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0
    assert "bad.yaml" in proc.stderr and "p_productoin_path" in proc.stderr


def test_shipped_selector_loads():
    sel, meta = load_selector(shipped_selector())
    memory = read_selector(shipped_selector())["memory"]
    assert meta["config"]["episodes"] >= 800 and meta["config"]["memory"] == memory
    assert isinstance(sel, NumpyRecurrentSelector if memory == "gru" else NumpySelector)
