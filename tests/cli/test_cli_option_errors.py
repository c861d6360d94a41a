"""Ordinary command-line mistakes: one line naming the option and what was expected, exit 2,
no traceback, and no work (no progress bar, no episode) before the error."""

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

FLEETCAL = str(Path(sys.executable).with_name("fleetcal"))


def _fail(*argv: str, cwd: Path | None = None, timeout: float = 120) -> str:
    t0 = time.monotonic()
    proc = subprocess.run(
        [FLEETCAL, *argv], capture_output=True, text=True, timeout=timeout, cwd=cwd
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "Traceback" not in out, out
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "━" not in out and "episodes" not in proc.stdout, out  # no progress bar first
    return " ".join(lines[0].split()) + f" ({time.monotonic() - t0:.1f} s)"


def test_busy_coordinator_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        err = _fail(
            "coordinator", "--listen", f"tcp/127.0.0.1:{port}", "--db", "c.db",
            "--http-port", "0", cwd=tmp_path, timeout=30,
        )  # fmt: skip
    assert "--listen" in err and "already in use" in err and str(port) in err


def test_busy_status_page_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with socket.socket() as z:
            z.bind(("127.0.0.1", 0))
            free = z.getsockname()[1]
        err = _fail(
            "coordinator", "--listen", f"tcp/127.0.0.1:{free}", "--db", "c.db",
            "--http-port", str(port), cwd=tmp_path, timeout=30,
        )  # fmt: skip
    assert "--http-port" in err and str(port) in err


@pytest.mark.parametrize("bad", ["bogus", "tcp/127.0.0.1", "tcp/127.0.0.1:99999", "http://x:1"])
def test_malformed_telemetry_endpoint(bad):
    err = _fail("run", "quickstart", "--telemetry", bad)
    assert "--telemetry" in err and f"'{bad}'" in err and "tcp/127.0.0.1:7447" in err


def test_malformed_listen_endpoint(tmp_path):
    err = _fail("coordinator", "--listen", "bogus", "--db", "c.db", cwd=tmp_path)
    assert "--listen" in err and "'bogus'" in err


def test_non_numeric_robot_list():
    err = _fail("bench", "cell", "--robots", "1,abc")
    assert "--robots" in err and "'abc'" in err


def test_unknown_bench_core_robot():
    err = _fail("bench", "core", "--models", "ur5,ur6")
    assert "--models" in err and "ur6" in err and "irb120" in err
    err = _fail("bench", "core", "--robots", "ur5,ur5")  # the earlier name still works
    assert "--models" in err and "more than once" in err


def test_missing_checkpoint():
    err = _fail("evaluate", "--scenario", "quickstart", "--checkpoint", "/nope.pt")
    assert "/nope.pt" in err and "--checkpoint" in err and "not found" in err


def test_not_a_checkpoint(tmp_path):
    bogus = tmp_path / "policy.pt"
    bogus.write_text("not a checkpoint")
    err = _fail("evaluate", "--scenario", "quickstart", "--checkpoint", str(bogus))
    assert "--checkpoint" in err and "not a usable policy checkpoint" in err


def test_unknown_calibrator_before_any_progress():
    err = _fail("run", "quickstart", "--calibrators", "lm,foo", "--no-plots")
    assert "--calibrators" in err and "'foo'" in err and "ekf" in err


def test_unknown_scenario_name():
    err = _fail("run", "quickstrat")
    assert "quickstrat" in err and "quickstart" in err


def test_unknown_factory_scheduler():
    err = _fail("factory", "fleet_factory", "--schedulers", "detector,magic")
    assert "--schedulers" in err and "magic" in err


def test_bad_calibrator_option_value_names_file_and_line(tmp_path):
    """A wrong option value is caught before any episode, with the file and line of the key."""
    path = tmp_path / "bad_opt.yaml"
    path.write_text(
        "name: bad_opt\niterations: 3\ncell:\n  robots:\n    - {id: r0, model: ur5}\n"
        "calibrators:\n  - name: lm\n    kind: lm\n    options:\n      max_nfev: 1.5\n"
    )
    err = _fail("run", str(path), "--no-plots", cwd=tmp_path)
    assert f"{path}:10:" in err and "calibrators.0.options.max_nfev" in err and "1.5" in err


def test_engine_ray_without_ray_names_the_extra(tmp_path):
    """As on an install without the extra: `import ray` fails."""
    code = (
        "import sys; sys.modules['ray'] = None; from fleetcal.cli.main import main; "
        "sys.exit(main(sys.argv[1:]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "run", "quickstart", "--engine", "ray"],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "fleetcal[ray]" in lines[0], proc.stderr
    assert not (tmp_path / "runs").exists()


def test_address_without_engine_ray():
    assert "--address" in _fail("run", "quickstart", "--address", "auto")


def test_workers_with_address():
    assert "--workers" in _fail("evaluate", "--suite", "--engine", "ray", "--address", "auto",
                                "--workers", "2")  # fmt: skip


def test_ray_address_where_nothing_listens():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    err = _fail("run", "quickstart", "--engine", "ray", "--address", f"127.0.0.1:{port}")
    assert "--address" in err and f"127.0.0.1:{port}" in err
    assert "HOST:PORT" in _fail("run", "quickstart", "--engine", "ray", "--address", "nowhere")


def test_tune_bad_options():
    assert "--kinds" in _fail("tune", "--kinds", "rl")
    assert "--scenarios" in _fail("tune", "quickstart", "--scenarios", "a")
    assert "--seeds" in _fail("tune", "--seeds", "0")


def test_evaluate_refuses_a_bad_option_value_before_any_episode(tmp_path):
    """A bad option value once made every episode count as an unbuildable world: an empty
    table and exit 0."""
    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\nepisodes: 1\niterations: 2\ncell:\n  robots:\n    - {id: r0, model: ur5}\n"
        "calibrators:\n  - {name: lm, kind: lm, options: {max_nfev: 1.5}}\n"
    )
    err = _fail("evaluate", "--scenario", str(path), cwd=tmp_path)
    assert "calibrators.0.options.max_nfev" in err and "s.yaml:8" in err


@pytest.mark.parametrize("selector", [False, True])
def test_export_refuses_a_file_that_is_not_a_checkpoint(tmp_path, selector):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a torch file")
    flags = ["--bank-selector"] if selector else []
    err = _fail("export", *flags, "--checkpoint", str(junk), "--onnx", str(tmp_path / "x.onnx"))
    assert "--checkpoint" in err and "not a usable" in err
    assert not (tmp_path / "x.onnx").exists()


def test_unknown_scenario_name_suggests_the_closest(tmp_path):
    err = _fail("run", "quickstartt", cwd=tmp_path)
    assert "did you mean 'quickstart'" in err


def test_a_suite_stem_as_a_name_says_where_the_suite_has_it(tmp_path):
    err = _fail("run", "sparse_irb120", cwd=tmp_path)
    assert "the shipped suite has it as " in err and "suite/sparse_irb120.yaml" in err


def test_report_of_a_damaged_results_file(tmp_path):
    (tmp_path / "results.json").write_text('{"schema": "fleetcal.results/1", "episodes": []}')
    err = _fail("report", str(tmp_path), "--no-plots")
    assert "results.json: field 'scenario' missing" in err


def test_train_config_that_is_not_one():
    scenario = str(Path(__file__).resolve().parents[2] / "scenarios" / "quickstart.yaml")
    err = _fail("train", "--config", scenario, "--iterations", "1")
    assert "quickstart.yaml: field 'runner' missing or not a section" in err


def test_factory_settings_typo_names_file_line_and_field(tmp_path):
    (tmp_path / "ff.yml").write_text("site: factory\ntolerence_mm: 0.5\n")
    err = _fail("factory", "fleet_factory", "--settings", "ff.yml", cwd=tmp_path)
    assert (
        "ff.yml:2: field 'tolerence_mm' unknown key" in err and "fleet_factory.factory.yml" in err
    )


def test_factory_iterations_zero():
    err = _fail("factory", "fleet_factory", "--iterations", "0")
    assert "--iterations: must be >= 1" in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--rate-hz", "0"], "--rate-hz: must be > 0 and finite"),
        (["--rate-hz", "inf"], "--rate-hz: must be > 0 and finite (got inf)"),
        (["--duration-s", "0"], "--duration-s: must be 2 to 86400 seconds"),
        (["--duration-s", "inf"], "--duration-s: must be 2 to 86400 seconds"),
        (["--duration-s", "nan"], "--duration-s: must be 2 to 86400 seconds"),
        (["--routers", "2"], "--routers: needs --shards"),
    ],
)
def test_bench_fleet_refuses_numbers_it_cannot_run(argv, expected):
    assert expected in _fail("bench", "fleet", "--robots", "10", *argv, timeout=30)


def test_bench_policy_missing_checkpoint():
    err = _fail("bench", "policy", "--checkpoint", "/nope.pt")
    assert "--checkpoint: /nope.pt: file not found" in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--updates", "5"], "--updates: expected 6-200"),
        (["--reps", "0"], "--reps: must be >= 1"),
        (["--cells", "a"], "--cells: 'a' is not an integer"),
        (["--env-steps", "-3"], "--env-steps: must be >= 1"),
    ],
)
def test_bench_policy_counts_are_checked_before_any_file(tmp_path, argv, expected):
    out = tmp_path / "bench"
    err = _fail("bench", "policy", *argv, "--out", str(out))
    assert expected in err and not out.exists()


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--scenario", "quickstart", "--resume"], "--resume: applies to `evaluate --suite` only"),
        (["--scenario", "quickstart", "--seeds", "1"], "--seeds: applies to `evaluate --suite`"),
        (["--suite", "--episodes", "2"], "--episodes: applies to `evaluate --scenario` only"),
    ],
)
def test_evaluate_refuses_an_option_of_its_other_mode(argv, expected):
    assert expected in _fail("evaluate", *argv)


def test_run_with_no_calibrator_and_on_a_folder(tmp_path):
    assert "--calibrators: empty" in _fail("run", "quickstart", "--calibrators", "")
    assert f"{tmp_path}: is a folder, not a YAML file" in _fail("run", str(tmp_path))


def test_coordinator_config_errors_are_one_line(tmp_path):
    (tmp_path / "syntax.yaml").write_text("site: [\n")
    err = _fail("coordinator", "--config", "syntax.yaml", "--db", "c.db", cwd=tmp_path)
    assert "syntax.yaml:2: YAML syntax error" in err
    (tmp_path / "typo.yaml").write_text("stale_after: 3\n")
    err = _fail("coordinator", "--config", "typo.yaml", "--db", "c.db", cwd=tmp_path)
    assert "field 'stale_after' unknown key" in err and "docs/fleet.md" in err
    err = _fail("coordinator", "--http-port", "70000", "--db", "c.db", cwd=tmp_path)
    assert err.startswith("error: --http-port: ")


def test_export_needs_an_onnx_suffix(tmp_path):
    err = _fail("export", "--onnx", str(tmp_path / "policy.txt"))
    assert "--onnx: must end in .onnx" in err


def test_export_refuses_a_folder_for_its_file(tmp_path):
    (tmp_path / "d.onnx").mkdir()
    err = _fail("export", "--onnx", str(tmp_path / "d.onnx"))
    assert "is a folder; name the .onnx file" in err


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--seed", "-1"], "--seed: must be >= 0"),
        (["--max-wall-s", "-1"], "--max-wall-s: must be > 0"),
    ],
)
def test_train_refuses_impossible_values(flags, expected):
    assert expected in _fail("train", *flags)


def test_train_refuses_a_guard_that_would_never_advance(tmp_path):
    shipped = Path(__file__).resolve().parents[2] / "fleetcal" / "policies" / "train_config.yaml"
    text = shipped.read_text().replace("guard_every: 10", "guard_every: 0")
    (tmp_path / "t.yaml").write_text(text)
    err = _fail("train", "--config", str(tmp_path / "t.yaml"), timeout=60)
    assert "t.yaml: training.guard_every: expected an integer >= 1, got 0" in err


def test_render_refuses_a_negative_episode_and_an_unknown_gl_backend(tmp_path, monkeypatch):
    assert "--episode: must be >= 0" in _fail("render", "quickstart", "--episode", "-1")
    monkeypatch.setenv("MUJOCO_GL", "vulkan")
    err = _fail("render", "quickstart", "--out", str(tmp_path / "x.png"))
    assert "'vulkan' is not a GL backend; set MUJOCO_GL to egl, osmesa or glfw" in err


def test_train_bank_out_is_checked_before_the_worlds(tmp_path):
    (tmp_path / "a_file").write_text("x")
    small = ["--episodes", "1", "--workers", "1", "--restarts", "1", "--epochs", "1"]
    err = _fail("train-bank", *small, "--out", str(tmp_path))
    assert "--out" in err and "is a folder" in err
    err = _fail("train-bank", *small, "--out", str(tmp_path / "a_file" / "sel.pt"))
    assert "--out" in err and "is a file, not a folder" in err


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["run", "quickstart", "--seed", "3"], "usage: fleetcal run "),
        (["bench", "cell", "--bogus"], "usage: fleetcal bench cell "),
        (["status", "--connect", "tcp/127.0.0.1:1", "--nope"], "usage: fleetcal status "),
    ],
)
def test_an_unknown_option_is_reported_by_its_own_command(argv, usage):
    unknown = " ".join(argv[2:] if argv[0] == "run" else argv[-1:])
    proc = subprocess.run([FLEETCAL, *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith(usage), proc.stderr  # that command's options, not every command
    assert f"error: unrecognized arguments: {unknown}" in proc.stderr
