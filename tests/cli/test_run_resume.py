"""`fleetcal run --resume`: a run stopped by Ctrl-C keeps its finished episodes in
episodes.partial.jsonl, and resuming runs only the rest, to the same records an
uninterrupted run writes (episodes are seeded by index alone)."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.run_journal import JOURNAL_FILE, RunJournal, run_identity

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))
RUN = ("run", "quickstart", "--episodes", "8", "--calibrators", "lm,ekf", "--no-plots")


def _records(path: Path) -> list[dict]:
    """The episode records without their wall-clock fields."""
    doc = json.loads(path.read_text())
    for ep in doc["episodes"]:
        for r in ep["robots"]:
            del r["update_ms_mean"], r["update_ms_max"]
    return doc["episodes"]


def _interrupted(out: Path, after: int, *extra: str) -> subprocess.CompletedProcess:
    """The run, sent SIGINT (Ctrl-C) once its journal holds `after` episodes."""
    proc = subprocess.Popen(
        [FLEETCAL, *RUN, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    journal = out / JOURNAL_FILE
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        if journal.is_file() and len(journal.read_text().splitlines()) >= after:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.01)
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def _run(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_run_resumes_to_the_records_of_an_uninterrupted_one(tmp_path, workers):
    whole = _run(*RUN, "--out", "whole", "--workers", workers, cwd=tmp_path)
    assert whole.returncode == 0, whole.stderr
    assert not (tmp_path / "whole" / JOURNAL_FILE).exists()  # gone once results.json is written

    part = tmp_path / "part"
    stopped = _interrupted(part, 3, "--workers", workers)
    assert stopped.returncode == 130, stopped.stderr
    assert "--resume" in stopped.stderr and "Traceback" not in stopped.stderr
    assert not (part / "results.json").exists()
    held = len((part / JOURNAL_FILE).read_text().splitlines())
    assert 3 <= held < 16  # stopped part way

    resumed = _run(*RUN, "--out", "part", "--workers", workers, "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{16 - held} episode runs in" in resumed.stdout
    assert f"{held} kept from the interrupted run" in resumed.stdout
    assert _records(part / "results.json") == _records(tmp_path / "whole" / "results.json")
    assert json.loads((part / "results.json").read_text())["resumed_episode_runs"] == held
    assert not (part / JOURNAL_FILE).exists()


def test_without_resume_a_journal_is_said_and_started_over(tmp_path):
    small = ("run", "quickstart", "--episodes", "2", "--iterations", "3", "--calibrators", "lm")
    assert _run(*small, "--out", "o", cwd=tmp_path).returncode == 0
    journal = tmp_path / "o" / JOURNAL_FILE
    line = {"schema": "fleetcal.run-episode/1", "run": "x", "record": {}}
    journal.write_text(json.dumps(line) + "\n")
    proc = _run(*small, "--out", "o", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "holds 1 episode runs of an interrupted run: starting over" in " ".join(
        proc.stderr.split()
    )
    assert not journal.exists()


def test_records_of_another_run_are_not_kept(tmp_path):
    loaded = load_scenario("quickstart")
    lm = [CalibratorEntry(name="lm", kind="lm")]
    ident = run_identity(loaded.scenario, lm)
    other = run_identity(
        loaded.scenario, [CalibratorEntry(name="lm", kind="lm", options={"lam0": 1.0})]
    )
    assert ident != other
    longer = loaded.scenario.model_copy(update={"iterations": 31})
    assert run_identity(longer, lm) != ident

    j = RunJournal(tmp_path, other, resume=False)
    j.open()
    j.add({"calibrator": "lm", "episode": 0, "robots": []})
    j.close()
    again = RunJournal(tmp_path, ident, resume=True)
    assert again.kept == {} and again.other == 1
    same = RunJournal(tmp_path, other, resume=True)
    assert list(same.kept) == [("lm", 0)] and same.other == 0


def test_a_line_cut_short_runs_again_and_a_foreign_file_is_refused(tmp_path):
    j = RunJournal(tmp_path, "id", resume=False)
    j.open()
    j.add({"calibrator": "lm", "episode": 0})
    j.add({"calibrator": "lm", "episode": 1})
    j.close()
    path = tmp_path / JOURNAL_FILE
    path.write_text(path.read_text()[:-20])  # the run died mid-write
    assert list(RunJournal(tmp_path, "id", resume=True).kept) == [("lm", 0)]

    path.write_text('{"file": "quickstart", "seed_index": 0}\n')  # a suite's episodes file
    with pytest.raises(ConfigError) as exc:
        RunJournal(tmp_path, "id", resume=True)
    assert JOURNAL_FILE in exc.value.describe() and "not a journal" in exc.value.describe()
