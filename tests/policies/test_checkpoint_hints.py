"""A checkpoint of the wrong kind says what it is and which file to use instead."""

import torch

from fleetcal.policies.bank_selector import shipped_selector
from fleetcal.policies.checkpoint_check import unusable_reason
from fleetcal.policies.policy_checkpoint import shipped_checkpoint


def test_each_wrong_file_names_what_it_is(tmp_path):
    assert "this is a bank selector (kind rl_bank" in unusable_reason("rl", shipped_selector())
    assert "this is an RL policy checkpoint" in unusable_reason("rl_bank", shipped_checkpoint())
    model = tmp_path / "model_3.pt"
    torch.save({"actor_state_dict": {"w": torch.zeros(2)}, "iter": 3}, model)
    assert "rsl-rl model_*.pt: use the run's calibration_policy.pt" in unusable_reason("rl", model)
    assert unusable_reason("rl", shipped_checkpoint()) is None


def test_another_version_of_the_same_file_says_so(tmp_path):
    old = tmp_path / "old_selector.pt"
    torch.save({"format": "fleetcal-bank-selector/5"}, old)
    why = unusable_reason("rl_bank", old)
    assert "fleetcal-bank-selector/5, another version of the format" in why
    assert "kind rl_bank" not in why
