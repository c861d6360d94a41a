"""A run warns, before it starts, of an arm that carries more than its rated payload."""

from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.experiments.runner import payload_warnings

SCENARIO = """name: heavy
episodes: 1
iterations: 30
cell:
  robots:
    - {{id: r0, model: ur5, payload_kg: {p0}}}
    - {{id: r1, model: irb120, base: {{position_m: [1.5, 0, 0]}}}}
poses: {{program: trajectory, count: 10, per_iteration: 4, cycle_payload_kg: {cycle}}}
disturbances:
  - {{type: payload_change, start: 10, payload_kg: {change}, robots: [r1]}}
"""


def _warnings(tmp_path, p0=1.0, cycle=0.0, change=1.0):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO.format(p0=p0, cycle=cycle, change=change))
    return payload_warnings(load_scenario(path))


def test_within_the_ratings_says_nothing(tmp_path):
    assert _warnings(tmp_path) == []


def test_each_way_past_the_rating_is_named(tmp_path):
    (line,) = _warnings(tmp_path, p0=2000.0)
    assert line == "robot 'r0' (ur5) carries up to 2000 kg, above its rated payload of 5 kg"
    (line,) = _warnings(tmp_path, change=3.5)  # the IRB 120 is rated 3 kg
    assert line.startswith("robot 'r1' (irb120) carries up to 3.5 kg")
    assert len(_warnings(tmp_path, p0=3.0, cycle=2.5)) == 2  # 5.5 kg, and 1 kg + 2.5 kg
