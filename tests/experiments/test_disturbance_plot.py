"""disturbances.png shows only disturbances the run reached: a shortened --iterations that
ends before one starts writes no empty figure."""

from fleetcal.experiments.plots import disturbance_windows


def test_a_disturbance_past_the_run_gets_no_window(tmp_path):
    doc = {
        "scenario": {
            "name": "late",
            "iterations": 10,
            "disturbances": [{"type": "joint_fault", "start": 20, "duration": 0}],
        },
        "episodes": [],
    }
    assert disturbance_windows(doc, tmp_path / "d.png") is None
    assert not (tmp_path / "d.png").exists()
