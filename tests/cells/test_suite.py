"""The dm_control-style suite passes dm_env's own EnvironmentTestMixin, and its physics is a
dm_control Physics that renders the cell."""

from __future__ import annotations

import numpy as np
import pytest
from absl.testing import absltest
from dm_control.mujoco import Physics
from dm_env import test_utils

from fleetcal.cells import suite


class WorkspaceGridUR5Test(test_utils.EnvironmentTestMixin, absltest.TestCase):
    def make_object_under_test(self):
        return suite.load("ur5", "workspace_grid", environment_kwargs={"time_limit": 6})

    def make_action_sequence(self):
        for _ in range(8):  # past the time limit: LAST, then FIRST again
            yield self.make_action()


def test_every_task_scenario_exists_and_unknown_ones_are_refused():
    for robot, task in suite.ALL_TASKS:
        assert suite.scenario_path(robot, task).is_file()
    with pytest.raises(ValueError, match="unknown task"):
        suite.load("ur5", "juggling")


def test_time_limit_is_a_truncation_and_physics_renders():
    env = suite.load("irb120", "static_point", environment_kwargs={"time_limit": 2})
    ts = env.reset()
    assert set(ts.observation) == {"gn_step", "deviation", "mask", "globals"}
    steps = [env.step(np.zeros(39, np.float32)) for _ in range(2)]
    assert steps[-1].last() and steps[-1].discount == 1.0  # time out, not a failure
    assert isinstance(env.physics, Physics)
    pixels = env.physics.render(120, 160, camera_id="overview")
    assert pixels.shape == (120, 160, 3) and pixels.std() > 5


def test_dm_controls_random_seeds_the_episode_and_unknown_kwargs_are_refused() -> None:
    a = suite.load("ur5", "static_point", task_kwargs={"random": 3}).reset().observation
    b = suite.load("ur5", "static_point", task_kwargs={"episode": 3}).reset().observation
    assert all(np.array_equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match=r"task_kwargs: unknown key\(s\) \['seed'\]"):
        suite.load("ur5", "static_point", task_kwargs={"seed": 1})
    with pytest.raises(ValueError, match=r"environment_kwargs: unknown key\(s\)"):
        suite.load("ur5", "static_point", environment_kwargs={"flat_observation": True})
