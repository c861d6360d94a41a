"""A robot with no reading gets a hint at the likely cause: a tracker delay longer than the
run, or else the layout (obstacles, bases, the poses region)."""

from fleetcal.experiments.runner import unmeasured


def _doc(delay: int, iterations: int = 5, delivered: int = 0) -> dict:
    robot = {"id": "r0", "delivered": [delivered] * iterations}
    robot |= {"skipped_collision": [0] * iterations, "lost_occlusion": [0] * iterations}
    scenario = {"iterations": iterations, "cell": {"tracker": {"delay_iterations": delay}}}
    return {"scenario": scenario, "episodes": [{"robots": [robot]}]}


def test_a_delay_past_the_run_is_named():
    (line,) = unmeasured(_doc(delay=8))
    assert line.endswith(
        "cell.tracker.delay_iterations (8) holds every reading past the last of the 5 iterations"
    ), line


def test_otherwise_the_layout_is_named():
    (line,) = unmeasured(_doc(delay=2))
    assert line.endswith("check cell.obstacles, the robots' bases and the poses region"), line
    assert unmeasured(_doc(delay=8, delivered=3)) == []
