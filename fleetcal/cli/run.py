"""`fleetcal run`: run a cell scenario, print its table, write results.json and plots."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.markup import escape

from fleetcal.cells import option_values as checks
from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_resolved import resolved
from fleetcal.cli.engine_options import add_engine_options, engine_spec
from fleetcal.cli.interrupts import interrupted
from fleetcal.cli.path_args import path_arg

if TYPE_CHECKING:
    from fleetcal.experiments.run_journal import RunJournal
    from fleetcal.experiments.runner import PreparedRun

# The runner, plots and tables load in run_command: `fleetcal --help` and option errors stay fast.


def _csv(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def register(subparsers: argparse._SubParsersAction) -> None:
    r = subparsers.add_parser("run", help="run a cell scenario YAML: tables, results.json, plots")
    r.add_argument(
        "scenario",
        help="a scenario YAML file, or the name of a shipped one (`fleetcal scenarios` lists them)",
    )
    r.add_argument("--episodes", type=int, help="seeds per calibrator (overrides the file)")
    r.add_argument("--iterations", type=int, help="iterations per episode (overrides the file)")
    r.add_argument(
        "--out", type=path_arg, help="output directory (default: the scenario's output.dir)"
    )
    r.add_argument("--calibrators", type=_csv, help="comma list of calibrator names to run")
    add_engine_options(
        r, "worker processes, or the CPUs of a local Ray cluster (default: 1; Ray: all CPUs)"
    )
    r.add_argument(
        "--telemetry",
        metavar="ENDPOINT",
        help="publish robot telemetry to a coordinator, e.g. tcp/127.0.0.1:7447",
    )
    r.add_argument(
        "--site",
        help="coordinator site the telemetry goes to, or site/group for a sharded site's "
        "coordinator (default: the coordinator's default, 'site')",
    )
    r.add_argument("--no-plots", action="store_true", help="skip convergence.png/final_error.png")
    r.add_argument(
        "--resume",
        action="store_true",
        help="keep the episodes an interrupted run of the same scenario, calibrators and code "
        "finished in --out (episodes.partial.jsonl) and run only the rest",
    )
    r.set_defaults(func=run_command)


def _check_numbers(args: argparse.Namespace) -> None:
    checks.at_least(args.episodes, "--episodes")
    checks.at_least(args.iterations, "--iterations")
    if args.telemetry is not None and args.engine != "local":
        raise ConfigError(None, "--engine", "--telemetry runs episodes in this process: use local")
    if args.telemetry is not None:
        checks.endpoint(args.telemetry, "--telemetry")
    if args.site is not None and args.telemetry is None:
        raise ConfigError(None, "--site", "only means something with --telemetry ENDPOINT")
    if args.site is not None:
        from fleetcal.fleet.keys import valid_name

        chunks = args.site.split("/")
        if len(chunks) > 2 or not all(valid_name(c) for c in chunks):
            why = (
                f"{args.site!r}: a site, or site/group for a sharded site; each 1-64 of "
                "[A-Za-z0-9_-.], not a reserved key word"
            )
            raise ConfigError(None, "--site", why + " (telemetry, cmd, coordinator, ...)")
    if args.calibrators is not None and not args.calibrators:
        raise ConfigError(None, "--calibrators", "empty: name at least one calibrator")


def _earlier_run(out: Path, journaled: bool) -> str | None:
    """What this run will replace in out, said before it starts (Ctrl-C keeps it); with a
    journal there, that run's episode runs stay in it."""
    path = out / "results.json"
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        what = f"'{doc['scenario']['name']}', {len(doc['episodes'])} episode runs, {doc['created']}"
    except (OSError, ValueError, KeyError, TypeError):
        what = "a file this version cannot read"
    kept = (
        " (its episode runs stay in the journal: while the code, robot files and settings "
        "are the same, that run's command with --resume writes it again without running them)"
        if journaled
        else ""
    )
    return f"{path} holds an earlier run ({what}); this run replaces it{kept}"


def _warn(errors: Console, line: str) -> None:
    """A warning on stderr, on one line (markup in it is text)."""
    errors.print(f"[bold yellow]warning:[/] {escape(line)}", highlight=False, soft_wrap=True)


def _finished_here(out: Path, prep: PreparedRun) -> bool:
    """Whether out/results.json is this run's, finished: the same resolved scenario (its
    episodes and iterations included) and the same calibrator rows. Anything else there is
    an earlier run that this one replaces, as without --resume."""
    try:
        doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(doc, dict):
        return False
    path = prep.loaded.path
    scenario = resolved(prep.loaded.scenario, path.parent if path else None)
    rows = [e.model_dump(mode="json") for e in prep.entries]
    return doc.get("scenario") == scenario and doc.get("calibrators") == rows


def _journal_notes(journal: RunJournal, resume: bool, finished: bool = False) -> list[str]:
    """What the journal in --out holds, said before the run starts (finished: a results.json
    is there, whose own warning tells of the journal)."""
    notes = []
    if not resume and journal.held and not finished:
        notes.append(
            f"{journal.path} holds {journal.held} episode runs of earlier runs: this run "
            "does not use them (--resume would use those of this same world); they stay in it"
        )
    if resume and journal.other:
        notes.append(
            f"{journal.other} episode runs in {journal.path} are of another scenario, robot "
            "file, calibrator or code version, or past --episodes: this run does not use them; "
            "they stay in it"
        )
    if resume and not journal.kept:
        notes.append(f"--resume: no finished episode of this run in {journal.path}: running all")
    return notes


PIPE_WIDTH = 260


def make_console() -> Console:
    """Tables are wide: give pipes and CI logs room for the whole results table (about 250
    columns) instead of rich's 80-column default; a terminal gets it in parts that fit."""
    console = Console()
    if not console.is_terminal:
        console = Console(width=PIPE_WIDTH)
    return console


def run_command(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    console = make_console()
    errors = Console(stderr=True)
    if not errors.is_terminal:  # one line per warning in logs, as the tables
        errors = Console(stderr=True, width=PIPE_WIDTH)
    _check_numbers(args)
    spec = engine_spec(args)
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from fleetcal.experiments.report import print_report
    from fleetcal.experiments.runner import (
        RunRequest,
        check_telemetry_names,
        prepare,
        run_scenario,
        unmeasured,
        write_results,
    )

    req = RunRequest(
        args.scenario,
        args.episodes,
        args.iterations,
        args.out,
        args.calibrators,
        spec.workers,
        spec.kind,
        spec.address,
    )
    with console.status("loading the scenario and compiling kernels"):
        prep = prepare(req)
    if args.telemetry is not None:
        check_telemetry_names(prep.loaded)
    sc = prep.loaded.scenario
    out = checks.output_dir(args.out or Path(sc.output.dir.format(name=sc.name)), "--out")
    from fleetcal.experiments.plot_names import PLOT_FILES
    from fleetcal.experiments.run_journal import JOURNAL_FILE

    plotted = sc.output.plots and not args.no_plots
    checks.files_in(out, ["results.json", JOURNAL_FILE, *(PLOT_FILES if plotted else ())], "--out")
    from fleetcal.experiments.run_journal import RunJournal, row_key, world_identity

    for line in prep.warnings:
        _warn(errors, line)
    rows = {e.name: row_key(e) for e in prep.entries}
    world = world_identity(prep.loaded, telemetry=args.telemetry is not None)
    journal = RunJournal(out, world, rows, args.resume, sc.episodes)
    whole = len(journal.kept) == len(prep.entries) * sc.episodes  # every record still usable
    if args.resume and _finished_here(out, prep) and (whole or not journal.path.exists()):
        errors.print(
            f"nothing to resume: {escape(str(out / 'results.json'))} holds this run, finished "
            "(the same scenario, episodes and calibrators); run without --resume to run it again",
            highlight=False,
            soft_wrap=True,
        )
        return 0
    earlier = _earlier_run(out, journal.path.is_file())
    # a finished run's kept journal is said once, in the line on the results it replaces
    for line in _journal_notes(journal, args.resume, finished=earlier is not None):
        _warn(errors, line)
    if earlier:
        _warn(errors, earlier)
    journal.open()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bar:
        task = bar.add_task(f"{sc.name} episodes", total=None, start=False)  # after warm-up

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        def warn(message: str) -> None:  # stderr: stdout keeps the results alone
            _warn(errors, message)

        try:
            doc = run_scenario(
                req,
                progress,
                telemetry=args.telemetry,
                site=args.site,
                warn=warn,
                prepared=prep,
                journal=journal,
                started=lambda: bar.start_task(task),
            )
        except (KeyboardInterrupt, SystemError) as exc:
            if not interrupted(exc):
                raise
            journal.close()
            bar.stop()
            total = len(prep.entries) * sc.episodes
            also = f" (beside {journal.held} of an earlier run)" if journal.held else ""
            errors.print(
                f"interrupted: {journal.saved} of {total} episode runs are kept in "
                f"{journal.path}{also}; the same command with --resume runs only the rest",
                highlight=False,
            )
            return 130
        finally:
            journal.close()
    stale = []
    if earlier:  # plots beside the results this run replaces describe that run
        from fleetcal.experiments.plots import remove_plots

        stale = remove_plots(out)
    path = write_results(doc, out)
    journal.compact()
    if journal.compact_error:
        _warn(errors, journal.compact_error)
    print_report(doc, console)
    for line in unmeasured(doc):
        _warn(errors, line)
    if plotted:
        from fleetcal.experiments.plots import write_all  # matplotlib: only when plotting

        try:
            for p in write_all(doc, out):
                console.print(f"plot: {p}")
        except (KeyboardInterrupt, SystemError) as exc:
            if not interrupted(exc):
                raise
            errors.print(
                f"interrupted while writing the plots: {escape(str(path))} is complete; "
                f"`fleetcal report {escape(str(out))}` writes them",
                highlight=False,
                soft_wrap=True,
            )
            return 130
    else:
        for p in stale:
            console.print(f"removed {p} (an earlier run's plot)")
    kept = doc["resumed_episode_runs"]
    ran = len(doc["episodes"]) - kept
    console.print(
        f"results: {path}  ({ran} episode run{'' if ran == 1 else 's'} in "
        f"{doc['wall_time_s']:.1f} s, "
        + (f"{kept} kept from the journal, " if kept else "")
        + f"as the bar shows; {time.perf_counter() - t_start:.1f} s in all with loading, "
        + ("kernel compilation, tables and plots)" if plotted else "kernel compilation and tables)")
    )
    return 0
