"""`fleetcal run --resume`: a run stopped by Ctrl-C keeps its finished episodes in
episodes.partial.jsonl, and resuming runs only the rest, to the same records an
uninterrupted run writes (episodes are seeded by index alone)."""

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_loader import load_scenario, with_overrides
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.run_journal import JOURNAL_FILE, RunJournal, row_key, world_identity

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))
RUN = ("run", "quickstart", "--episodes", "8", "--calibrators", "lm,ekf", "--no-plots")


def _records(path: Path) -> list[dict]:
    """The episode records without their wall-clock fields."""
    doc = json.loads(path.read_text())
    for ep in doc["episodes"]:
        for r in ep["robots"]:
            del r["update_ms_mean"], r["update_ms_max"]
    return doc["episodes"]


def _ctrl_c_as_in_a_terminal() -> None:
    """In the child before it starts: SIGINT delivered and handled by default, whatever the
    test process inherited or a library left set (an ignored or blocked SIGINT is inherited
    across exec, and the run would never see the Ctrl-C)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _interrupted(out: Path, after: int, *extra: str) -> subprocess.CompletedProcess:
    """The run, sent SIGINT (Ctrl-C) once its journal holds `after` episodes."""
    proc = subprocess.Popen(
        [FLEETCAL, *RUN, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_ctrl_c_as_in_a_terminal,
    )
    journal = out / JOURNAL_FILE
    deadline = time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        if journal.is_file() and len(journal.read_text().splitlines()) >= after:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(0.01)
    else:
        pytest.fail(f"the run ended (code {proc.returncode}) before its journal held {after}")
    stdout, stderr = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def _run(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=300, cwd=cwd)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_an_interrupted_run_resumes_to_the_records_of_an_uninterrupted_one(tmp_path, workers):
    whole = _run(*RUN, "--out", "whole", "--workers", workers, cwd=tmp_path)
    assert whole.returncode == 0, whole.stderr
    # kept beside results.json, one line per episode run
    assert len((tmp_path / "whole" / JOURNAL_FILE).read_text().splitlines()) == 16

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
    assert f"{held} kept from the journal" in resumed.stdout
    assert _records(part / "results.json") == _records(tmp_path / "whole" / "results.json")
    assert json.loads((part / "results.json").read_text())["resumed_episode_runs"] == held
    assert len((part / JOURNAL_FILE).read_text().splitlines()) == 16  # compacted


def test_a_run_without_resume_loses_no_journal_and_a_resume_keeps_what_still_fits(tmp_path):
    stopped = _interrupted(tmp_path / "o", 3)
    assert stopped.returncode == 130, stopped.stderr
    held = len((tmp_path / "o" / JOURNAL_FILE).read_text().splitlines())
    assert f"interrupted: {held} of 16 episode runs are kept" in " ".join(stopped.stderr.split())

    # the same folder, no --resume, stopped at once: the earlier lines are still there
    again = _interrupted(tmp_path / "o", held + 1)
    assert "this run does not use them" in " ".join(again.stderr.split())
    assert len((tmp_path / "o" / JOURNAL_FILE).read_text().splitlines()) > held

    # more episodes and the rows in another order: every kept record still counts
    more = ("--episodes", "9", "--calibrators", "ekf,lm")
    proc = _run(*RUN, "--out", "o", "--resume", *more, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    kept = json.loads((tmp_path / "o" / "results.json").read_text())["resumed_episode_runs"]
    assert held <= kept < 18, proc.stdout
    whole = _run(*RUN, "--out", "whole", *more, cwd=tmp_path)
    assert whole.returncode == 0, whole.stderr
    assert _records(tmp_path / "o" / "results.json") == _records(
        tmp_path / "whole" / "results.json"
    )


def _journal(tmp_path: Path, world: str = "w", rows: dict | None = None) -> RunJournal:
    rows = rows or {"lm": "row-lm"}
    return RunJournal(tmp_path, world, rows, resume=True, episodes=3)


def test_records_of_another_world_row_or_episode_count_are_not_kept(tmp_path):
    j = _journal(tmp_path)
    j.open()
    for ep in range(3):
        j.add({"calibrator": "lm", "episode": ep, "robots": []})
    j.close()
    assert sorted(_journal(tmp_path).kept) == [("lm", 0), ("lm", 1), ("lm", 2)]
    other_world = _journal(tmp_path, world="w2")
    assert other_world.kept == {} and other_world.other == 3
    other_row = _journal(tmp_path, rows={"lm": "row-lm-with-other-options"})
    assert other_row.kept == {} and other_row.other == 3
    fewer = RunJournal(tmp_path, "w", {"lm": "row-lm"}, resume=True, episodes=2)
    assert sorted(fewer.kept) == [("lm", 0), ("lm", 1)] and fewer.other == 1


def test_the_world_is_the_scenario_its_robot_tables_and_the_code(tmp_path):
    loaded = load_scenario("quickstart")
    world = world_identity(loaded)
    assert world_identity(with_overrides(loaded, episodes=3)) == world  # counts are not worlds
    assert world_identity(with_overrides(loaded, iterations=31)) != world
    assert world_identity(loaded, telemetry=True) != world  # a coordinator's orders took part
    robot = dataclasses.replace(loaded.robots[0], repeatability=loaded.robots[0].repeatability * 2)
    edited = dataclasses.replace(loaded, robots=(robot,))
    assert world_identity(edited) != world  # the robot file changed, its path did not
    lm = CalibratorEntry(name="lm", kind="lm")
    assert row_key(lm) != row_key(CalibratorEntry(name="lm", kind="lm", options={"lam0": 1.0}))
    assert row_key(lm) != row_key(CalibratorEntry(name="lm2", kind="lm"))


def test_a_line_cut_short_runs_again_and_an_edited_or_foreign_one_is_refused(tmp_path):
    j = _journal(tmp_path)
    j.open()
    j.add({"calibrator": "lm", "episode": 0, "robots": [{"trace_mm": [1.0, 0.5]}]})
    j.add({"calibrator": "lm", "episode": 1, "robots": [{"trace_mm": [1.0, 0.4]}]})
    j.close()
    path = tmp_path / JOURNAL_FILE
    text = path.read_text()
    path.write_text(text[:-20])  # the run died mid-write
    assert list(_journal(tmp_path).kept) == [("lm", 0)]

    path.write_text(text.replace("0.4", "0.04"))  # a hand-made improvement
    with pytest.raises(ConfigError) as exc:
        _journal(tmp_path)
    assert f"{JOURNAL_FILE}:2:" in exc.value.describe() and "checksum" in exc.value.describe()

    path.write_text('{"file": "quickstart", "seed_index": 0}\n')  # a suite's episodes file
    with pytest.raises(ConfigError) as exc:
        _journal(tmp_path)
    assert JOURNAL_FILE in exc.value.describe() and "not a journal" in exc.value.describe()


def _children(pid: int) -> list[int]:
    """Processes whose parent is pid (from /proc: no extra dependency)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_run_takes_its_worker_processes_with_it(tmp_path, sig):
    out = tmp_path / "k"
    proc = subprocess.Popen(
        [FLEETCAL, *RUN, "--out", str(out), "--workers", "2", "--episodes", "20"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    journal, deadline = out / JOURNAL_FILE, time.monotonic() + 240
    while proc.poll() is None and time.monotonic() < deadline:
        if journal.is_file() and journal.read_text().count("\n") >= 1:
            break
        time.sleep(0.02)
    workers = _children(proc.pid)
    assert len(workers) >= 2, workers  # the pool's processes (and its resource tracker)
    proc.send_signal(sig)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if Path(f"/proc/{w}").exists()]
    for w in alive:  # leave nothing behind whatever the outcome
        with contextlib.suppress(ProcessLookupError):
            os.kill(w, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived their run"


def test_resume_of_a_finished_run_runs_nothing_and_keeps_its_results(tmp_path):
    """--resume of that very run says there is nothing to resume (exit 0) instead of
    running it again; a run of another shape (more episodes) runs, replacing it, as without
    --resume, and reuses the episode its journal kept."""
    small = ("run", "quickstart", "--episodes", "1", "--calibrators", "lm", "--no-plots")
    assert _run(*small, "--out", "o", cwd=tmp_path).returncode == 0
    before = (tmp_path / "o" / "results.json").read_bytes()
    again = _run(*small, "--out", "o", "--resume", cwd=tmp_path)
    assert again.returncode == 0 and "nothing to resume" in again.stderr, again.stderr
    assert "episode runs in" not in again.stdout + again.stderr
    assert (tmp_path / "o" / "results.json").read_bytes() == before
    more = _run(*small[:2], "--episodes", "2", *small[4:], "--out", "o", "--resume", cwd=tmp_path)
    assert more.returncode == 0 and "nothing to resume" not in more.stderr, more.stderr
    doc = json.loads((tmp_path / "o" / "results.json").read_text())
    assert len(doc["episodes"]) == 2 and doc["resumed_episode_runs"] == 1


def test_a_smaller_run_that_replaces_a_finished_one_loses_none_of_its_records(tmp_path):
    """A finished run's journal stays: a smaller run into its folder (another --episodes and
    --calibrators, with --resume) replaces results.json, and the first command with --resume
    writes the first results again without running an episode."""
    first = ("run", "quickstart", "--episodes", "2", "--calibrators", "lm,ekf", "--no-plots")
    assert _run(*first, "--out", "o", cwd=tmp_path).returncode == 0
    records = _records(tmp_path / "o" / "results.json")
    small = ("run", "quickstart", "--episodes", "1", "--calibrators", "lm", "--no-plots")
    smaller = _run(*small, "--out", "o", "--resume", cwd=tmp_path)
    assert smaller.returncode == 0, smaller.stderr
    said = " ".join(smaller.stderr.split())
    assert "this run replaces it (its episode runs stay in the journal" in said
    assert "3 episode runs in" in said and "they stay in it" in said  # ekf 0-1 and lm 1
    assert len(json.loads((tmp_path / "o" / "results.json").read_text())["episodes"]) == 1
    again = _run(*first, "--out", "o", "--resume", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "4 kept from" in again.stdout, again.stdout
    assert _records(tmp_path / "o" / "results.json") == records
    assert json.loads((tmp_path / "o" / "results.json").read_text())["resumed_episode_runs"] == 4


def test_an_append_after_a_torn_line_starts_a_line_and_compaction_drops_the_tear(tmp_path):
    j = _journal(tmp_path)
    j.open()
    for ep in range(2):
        j.add({"calibrator": "lm", "episode": ep, "robots": []})
    j.close()
    path = tmp_path / JOURNAL_FILE
    path.write_text(path.read_text()[:-15])  # killed mid-write: episode 1's line is torn
    j = _journal(tmp_path)
    assert sorted(j.kept) == [("lm", 0)]
    j.open()
    j.add({"calibrator": "lm", "episode": 1, "robots": []})
    j.add({"calibrator": "lm", "episode": 2, "robots": []})
    j.close()
    assert sorted(_journal(tmp_path).kept) == [("lm", 0), ("lm", 1), ("lm", 2)]
    j2 = _journal(tmp_path)
    j2.open()
    j2.add({"calibrator": "lm", "episode": 0, "robots": []})  # a record written twice
    assert j2.compact() == 3
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(line) for line in lines)
    assert sorted(_journal(tmp_path).kept) == [("lm", 0), ("lm", 1), ("lm", 2)]


def test_compaction_drops_lines_no_run_can_use_and_keeps_the_rest(tmp_path):
    """As the whole file went before the journal was kept: a damaged, foreign or undecodable
    line would otherwise make every later --resume refuse the file."""
    j = _journal(tmp_path)
    j.open()
    j.add({"calibrator": "lm", "episode": 0, "robots": [{"trace_mm": [1.0, 0.4]}]})
    j.add({"calibrator": "lm", "episode": 1, "robots": [{"trace_mm": [1.0, 0.5]}]})
    j.close()
    path = tmp_path / JOURNAL_FILE
    text = path.read_text().replace("0.4", "0.04")  # edited: its checksum fails
    old_schema = text.splitlines()[1].replace("run-episode/2", "run-episode/1")
    path.write_bytes((text + old_schema + "\n").encode() + b"\xff\xfe binary\n")
    with pytest.raises(ConfigError):
        _journal(tmp_path)  # refused as it stands
    assert RunJournal(tmp_path, "w", {"lm": "row-lm"}, resume=False, episodes=3).compact() == 1
    assert sorted(_journal(tmp_path).kept) == [("lm", 1)]


def test_a_second_run_into_a_folder_being_written_is_refused(tmp_path):
    first = _journal(tmp_path)
    first.open()
    with pytest.raises(ConfigError) as exc:
        _journal(tmp_path).open()
    assert "another `fleetcal run` is writing this folder's journal" in exc.value.describe()
    first.close()
    second = _journal(tmp_path)
    second.open()  # free again
    second.close()


def test_a_compaction_that_cannot_write_leaves_the_journal_and_says_why(tmp_path, monkeypatch):
    j = _journal(tmp_path)
    j.open()
    j.add({"calibrator": "lm", "episode": 0, "robots": []})
    before = (tmp_path / JOURNAL_FILE).read_text()

    def full(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", full)
    j.compact()
    monkeypatch.undo()
    assert "not compacted" in j.compact_error and "No space left" in j.compact_error
    assert (tmp_path / JOURNAL_FILE).read_text() == before
    assert not list(tmp_path.glob("*.tmp"))


def test_resume_over_a_finished_run_of_another_world_runs_it_again(tmp_path):
    """results.json matches the request, but its records are of another world (code, robot
    files or settings changed since): --resume must run, not call the stale results done."""
    small = ("run", "quickstart", "--episodes", "1", "--calibrators", "lm", "--no-plots")
    assert _run(*small, "--out", "o", cwd=tmp_path).returncode == 0
    path = tmp_path / "o" / JOURNAL_FILE
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    path.write_text("".join(json.dumps({**d, "world": "before-an-edit"}) + "\n" for d in lines))
    again = _run(*small, "--out", "o", "--resume", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert "nothing to resume" not in again.stderr and "1 episode run in" in again.stdout
