"""A calibrator reading a recorded world sees bitwise what the live simulation shows it, and
rows sharing one recording cannot disturb each other (the cell is open loop)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.episode import EpisodeResult, run_episode
from fleetcal.experiments.recorded_world import RecordedWorld
from fleetcal.policies.registry import KINDS

SCENARIOS = Path(__file__).parents[2] / "scenarios"
FIELDS = (
    "trace_mm", "residual_mm", "delivered", "skipped_collision", "lost_occlusion",
    "temperature_K", "iso_ap_mm", "iso_rp_mm", "final_x", "extrapolation_mm", "crb_mm",
    "crb_extrapolation_mm",
)  # fmt: skip


def _same(a: EpisodeResult, b: EpisodeResult) -> None:
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x, y, equal_nan=True), f"{a.calibrator}: {f} differs"
    assert a.identifiable == b.identifiable and a.seed_spawn_key == b.seed_spawn_key


@pytest.mark.parametrize(
    ("scenario", "episode"),
    [("multi_robot_cell.yaml", 1), ("suite/joint_fault_ur5.yaml", 0)],
)
def test_every_calibrator_reads_the_recording_as_the_live_world(scenario, episode) -> None:
    """Every kind, run one after another on one recording (as `fleetcal run` and the suite
    do), against each run alone on its own live simulation: closing scores included, and
    the 4-arm cell with its collisions, occlusions and thermal ramp."""
    loaded = with_overrides(load_scenario(SCENARIOS / scenario), iterations=24)  # fault at 20
    entries = [CalibratorEntry(name=k, kind=k) for k in [*KINDS, "rl", "rl_bank"]]
    world = RecordedWorld(loaded, episode)
    shared = [run_episode(loaded, e, episode, world=world) for e in entries]
    for e, res in zip(entries, shared, strict=True):
        _same(res, run_episode(loaded, e, episode))
    if scenario.startswith("multi"):
        blocked = sum(o.skipped_collision.sum() + o.lost_occlusion.sum() for o in world.outcomes)
        assert blocked > 0


def test_a_recording_serves_only_its_own_episode() -> None:
    loaded = with_overrides(load_scenario(SCENARIOS / "quickstart.yaml"), iterations=3)
    world = RecordedWorld(loaded, 0)
    lm = CalibratorEntry(name="lm", kind="lm")
    with pytest.raises(ValueError, match="episode 0 of 3 iterations, not episode 1 of 3"):
        run_episode(loaded, lm, 1, world=world)
    for other in (
        with_overrides(loaded, iterations=4),
        load_scenario(SCENARIOS / "quickstart.yaml"),
    ):
        with pytest.raises(ValueError, match="another loaded scenario"):
            run_episode(other, lm, 0, world=world)
    with pytest.raises(ValueError, match="pass it to RecordedWorld"):
        run_episode(loaded, lm, 0, world=world, workspace=None)
    with pytest.raises(ValueError, match="observer watches a live simulation"):
        run_episode(loaded, lm, 0, world=world, observer=object())  # type: ignore[arg-type]
    identifiable = [np.arange(27)]
    world.closing(identifiable)
    with pytest.raises(ValueError, match="other identifiable subsets"):
        world.closing([np.arange(26)])
