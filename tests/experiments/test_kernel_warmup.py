"""The warm-up before a run's clock: each row once per process, on a short episode, and
nothing it leaves behind (caches, the twin's spare models) changes a result."""

import time

import fleetcal.experiments.episode as episode
from fleetcal.experiments import kernel_warmup
from fleetcal.experiments.runner import RunRequest, prepare


def test_each_row_warms_once_and_results_keep_their_bits(monkeypatch):
    req = RunRequest("quickstart", episodes=1, iterations=4, calibrators=["lm", "rl_bank"])
    prep = prepare(req)
    loaded, entries = prep.loaded, prep.entries
    cold = [episode.run_episode(loaded, e, 0).trace_mm for e in entries]
    monkeypatch.setattr(kernel_warmup, "_warm", set())
    original, seen = episode.run_episode, []

    def counted(short, entry, ep, **kw):
        seen.append((entry.name, short.scenario.iterations, short.scenario.episodes))
        return original(short, entry, ep, **kw)

    monkeypatch.setattr(episode, "run_episode", counted)
    kernel_warmup.warm_up(loaded, entries)
    kernel_warmup.warm_up(loaded, entries)  # already warm: nothing runs
    assert seen == [("lm", 3, 1), ("rl_bank", 3, 1)]
    monkeypatch.setattr(episode, "run_episode", original)
    warm = [episode.run_episode(loaded, e, 0).trace_mm for e in entries]
    for a, b in zip(cold, warm, strict=True):
        assert a.tobytes() == b.tobytes()


def test_the_run_warms_before_its_clock_and_each_job_warms(monkeypatch):
    from fleetcal.experiments import runner

    calls: list[str] = []

    def slow_warm_up(loaded, entries, episode):
        calls.append("warm " + ",".join(e.name for e in entries) + f" on {episode}")
        time.sleep(1.0)

    monkeypatch.setattr(runner, "warm_up", slow_warm_up)
    req = RunRequest("quickstart", episodes=1, iterations=2, calibrators=["lm", "ekf"])
    doc = runner.run_scenario(req, started=lambda: calls.append("clock"))
    assert calls == ["warm lm,ekf on 0", "clock"]
    assert doc["wall_time_s"] < 1.0  # the second of warm-up is not the episodes'
    calls.clear()
    rows = [e.model_dump() for e in prepare(req).entries]
    runner._world_job("quickstart", {"iterations": 2}, rows, 1)
    runner._episode_job("quickstart", {"iterations": 2}, rows[1], 0)
    assert calls == ["warm lm,ekf on 1", "warm ekf on 0"]  # the job's own world


def test_another_world_warms_again(monkeypatch):
    monkeypatch.setattr(kernel_warmup, "_warm", set())
    one = prepare(RunRequest("quickstart", iterations=3, calibrators=["lm"]))
    cell = prepare(RunRequest("multi_robot_cell", iterations=3, calibrators=["lm"]))
    kernel_warmup.warm_up(one.loaded, one.entries)
    kernel_warmup.warm_up(cell.loaded, cell.entries)
    again = prepare(RunRequest("quickstart", episodes=2, iterations=5, calibrators=["lm"]))
    kernel_warmup.warm_up(again.loaded, again.entries)  # the same world: counts do not count
    assert len(kernel_warmup._warm) == 2


def test_a_world_that_cannot_be_built_warms_nothing(monkeypatch):
    """The suite and evaluate skip such an episode: the warm-up must not fail it first."""
    import fleetcal.experiments.recorded_world as recorded_world
    from fleetcal.cells.errors import UnbuildableWorldError

    def unbuildable(*args, **kwargs):
        raise UnbuildableWorldError(None, "cell.robots.0", "no pose reachable from this base")

    monkeypatch.setattr(kernel_warmup, "_warm", set())
    monkeypatch.setattr(recorded_world, "RecordedWorld", unbuildable)
    prep = prepare(RunRequest("quickstart", iterations=3, calibrators=["lm"]))
    kernel_warmup.warm_up(prep.loaded, prep.entries, 5)
    assert kernel_warmup._warm == set()
