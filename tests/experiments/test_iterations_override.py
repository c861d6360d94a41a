"""--iterations reaches a disturbance past the file's own iterations: the file is checked as
the run will run it; without the override the disturbance is still refused."""

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.experiments.runner import RunRequest, prepare

TEXT = """name: late
episodes: 1
iterations: 10
cell:
  robots: [{id: r0, model: ur5}]
disturbances:
  - {type: joint_fault, start: 12, joint: 2, offset_deg: 0.05}
calibrators: [{name: lm, kind: lm}]
"""


def test_a_longer_run_takes_a_disturbance_past_the_files_end(tmp_path):
    path = tmp_path / "late.yaml"
    path.write_text(TEXT)
    prep = prepare(RunRequest(path, iterations=20))
    assert prep.loaded.scenario.iterations == 20
    assert prep.loaded.scenario.disturbances[0].start == 12
    for short in (None, 12):
        with pytest.raises(ConfigError, match="12 never happens"):
            prepare(RunRequest(path, iterations=short))


def test_a_worker_loads_the_file_as_prepare_did(tmp_path):
    from fleetcal.experiments.runner import _loaded, _picklable

    path = tmp_path / "late.yaml"
    path.write_text(TEXT)
    prep = prepare(RunRequest(path, iterations=20, workers=2))
    loaded = _loaded(_picklable(prep.source), prep.overrides)  # what each worker runs
    assert loaded.scenario.iterations == 20
