"""`fleetcal evaluate --suite`: every calibrator row on every suite scenario, paired by seed.

Seeds: suite seed i is episode SUITE_EPISODE_OFFSET + i of each scenario, i.e. the world drawn
from SeedSequence(scenario seed, spawn_key=(900000 + i,)). Training draws its worlds from
episode numbers at or above the training config's `episode_offset` (1 000 000, plus 100 000 per
training seed, training.py), so no suite world was ever trained on, whichever scenario file
training used. A test checks the two ranges stay disjoint.

Rows: the classics at their default tuning, every point of the oracle's tuning grid
(policies/tuning_grid.py) and, unless left out, `rl` on one checkpoint. All rows of a seed run
on the same world (common random numbers), simulated once and read by every row
(experiments/recorded_world.py; the record's `world_s`, apart from each row's `wall_s`); a
seed whose world cannot be built is skipped for every row and recorded. Seeds run outer,
scenarios inner, so a run stopped early still has the same seeds for every scenario.

A job is one scenario x one seed with every row (so a world that cannot be built is skipped for
all rows at once); jobs run in this process, on a process pool or as Ray tasks
(experiments/engine.py), and are written in job order whichever engine ran them.

Results go to `episodes.jsonl` (one line per scenario and seed, flushed as it completes). With
`resume`, rows already there for the same scenario file contents and the same row definition
(rl: the same checkpoint bytes) are kept and only missing rows run: adding `rl` to a finished
classics run costs only the rl episodes and stays paired. If the new rows did not face the
same world as the kept ones (the code changed between the runs), every row of that scenario and
seed is run again.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.cells.errors import ConfigError, UnbuildableWorldError
from fleetcal.cells.option_values import output_dir
from fleetcal.cells.scenario_loader import load_scenario
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.engine import EngineSpec, open_engine
from fleetcal.experiments.episode import run_episode
from fleetcal.experiments.kernel_warmup import warm_up
from fleetcal.experiments.provenance import git_commit
from fleetcal.experiments.recorded_world import RecordedWorld
from fleetcal.experiments.world_cache import WorldCache
from fleetcal.policies.tuning_grid import DEFAULT_CLASSICS, oracle_grid

SUITE_EPISODE_OFFSET = 900_000
MAX_SEEDS = 100_000  # keeps the suite below the training offset
EPISODES_FILE = "episodes.jsonl"
EARLIER_EPISODES_FILE = "episodes.earlier.jsonl"  # set aside by a start without --resume
RECORD_SCHEMA = "fleetcal.suite-episode/1"
RECORD_KEYS = frozenset({"file", "seed_index", "file_sha256", "skipped", "rows"})
TRACE_DECIMALS = 5  # 0.01 um: far below any difference the table shows

Log = Callable[[str], None]


@dataclass(frozen=True)
class SuiteRequest:
    suite_dir: Path
    out_dir: Path
    seeds: int = 50
    scenarios: list[str] | None = None  # file stems; None: every *.yaml in suite_dir
    include_rl: bool = True
    checkpoint: Path | None = None
    workers: int = 1
    resume: bool = False
    engine: str = "local"  # local | ray: where the (scenario, seed) jobs run
    address: str | None = None  # an existing Ray cluster


def suite_episode(seed_index: int) -> int:
    if not 0 <= seed_index < MAX_SEEDS:
        raise ValueError(f"suite seed index {seed_index} outside [0, {MAX_SEEDS})")
    return SUITE_EPISODE_OFFSET + seed_index


def suite_files(suite_dir: Path, names: list[str] | None = None) -> list[Path]:
    """The suite's scenario files, sorted; unknown names are ConfigErrors."""
    files = sorted(Path(suite_dir).glob("*.yaml"))
    if not files:
        raise ConfigError(
            Path(suite_dir), "--suite", "expected a folder holding scenario *.yaml files"
        )
    if names:
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:  # a scenario twice would pool its seeds twice (and tune's grid never ends)
            raise ConfigError(Path(suite_dir), "--scenarios", f"names {twice} more than once")
        stems = {p.stem: p for p in files}
        unknown = [n for n in names if n not in stems]
        if unknown:
            raise ConfigError(
                Path(suite_dir),
                "--scenarios",
                f"unknown {unknown}; expected names from {sorted(stems)}",
            )
        files = [stems[n] for n in names]
    return files


def suite_rows(include_rl: bool = True, checkpoint: Path | None = None) -> list[CalibratorEntry]:
    rows = [*DEFAULT_CLASSICS, *oracle_grid()]
    if include_rl:
        opts = {"checkpoint": str(checkpoint)} if checkpoint else {}
        rows.append(CalibratorEntry(name="rl", kind="rl", options=opts))
        rows.append(CalibratorEntry(name="rl_bank", kind="rl_bank"))
    return rows


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the file's sha256: what a kept record's file is checked by."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def row_identity(entry: CalibratorEntry) -> str:
    """What makes two runs of a row the same: kind, options, and for the learned rows the
    checkpoint bytes in place of its path (and rl_bank's report, whose default may move)."""
    ident: dict[str, Any] = {"kind": entry.kind, "options": dict(entry.options)}
    if entry.kind in ("rl", "rl_bank"):
        from fleetcal.policies.bank_selector import (
            DEFAULT_MIXTURE,
            DEFAULT_MIXTURE_RADIUS_MM,
            FITTED_BLEND_MIXTURE,
            FITTED_BLEND_RADIUS_MM,
            shipped_selector,
        )
        from fleetcal.policies.policy_checkpoint import shipped_checkpoint

        shipped = shipped_checkpoint() if entry.kind == "rl" else shipped_selector()
        options = dict(entry.options)
        ckpt = Path(options.pop("checkpoint", None) or shipped)
        ident = {"kind": entry.kind, "checkpoint_sha256": file_digest(ckpt)}
        if entry.kind == "rl_bank":  # the report's defaults, which a release may move
            ident["defaults"] = {
                "mixture": DEFAULT_MIXTURE,
                "fitted_blend_mixture": FITTED_BLEND_MIXTURE,
                "fitted_blend_radius_mm": FITTED_BLEND_RADIUS_MM,
                "mixture_radius_mm": DEFAULT_MIXTURE_RADIUS_MM,
            }
        if options:
            ident["options"] = options
    return json.dumps(ident, sort_keys=True)


def _disturbances(loaded: Any) -> list[dict]:
    return [d.model_dump(mode="json") for d in loaded.scenario.disturbances]


def run_seed(
    path: Path,
    entries: list[CalibratorEntry],
    identities: list[str],
    seed_index: int,
    commit: str = "unknown",
    validation: bool = False,
    worlds: WorldCache | None = None,
) -> dict[str, Any]:
    """One scenario x one seed: every given row on the same world. `commit`: the code the
    run imported (taken when the run starts, not when the record is written). `validation`:
    episode seed_index instead of the held-out suite seed, the validation episodes a
    candidate is chosen on (never a suite seed). `worlds`: where the world may already be
    recorded (a caller that runs rows one at a time on the same seeds); `world_s` is then
    the lookup's (loading and simulating where the world was not kept)."""
    episode = seed_index if validation else suite_episode(seed_index)
    world: RecordedWorld | str | None = None
    if worlds is not None and Path(path).is_file():
        digest = file_digest(path)
        t0 = time.perf_counter()
        loaded, world = worlds.get(path, digest, episode)
        world_s = time.perf_counter() - t0
    else:
        loaded = load_scenario(path)  # a missing or bad file: its one-line ConfigError
        digest = file_digest(path)
    rec: dict[str, Any] = {
        "schema": RECORD_SCHEMA,
        "file": path.stem,
        "file_sha256": digest,
        "scenario": loaded.scenario.name,
        "tags": list(loaded.scenario.tags),
        "disturbances": _disturbances(loaded),
        "iterations": loaded.scenario.iterations,
        "seed_index": seed_index,
        "episode": episode,
        "robot_ids": list(loaded.robot_ids),
        "skipped": None,
        "rows": {},
    }
    rec["git_commit"] = commit
    if world is None:
        t0 = time.perf_counter()
        try:  # one simulation of this world for every row (the cell never sees an estimate)
            world = RecordedWorld(loaded, episode)
        except UnbuildableWorldError as exc:  # skip this seed for all rows
            world = str(exc)
        world_s = time.perf_counter() - t0
    if isinstance(world, str):
        rec["skipped"] = world
        return rec
    rec["world_s"] = world_s
    warm_up(loaded, list(entries), episode)  # once per process, world and row: none timed
    for entry, ident in zip(entries, identities, strict=True):
        t0 = time.perf_counter()
        res = run_episode(loaded, entry, episode, closing_scores=False, world=world)
        rec["rows"][entry.name] = {
            "identity": ident,
            "trace_mm": np.round(res.trace_mm, TRACE_DECIMALS).tolist(),
            "update_ms": float(np.mean(res.update_ms)),
            "wall_s": time.perf_counter() - t0,
        }
    return rec


def read_records(path: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """(file stem, seed index) -> merged record; later lines add or replace rows. A truncated
    last line (a run stopped mid-write) is ignored."""
    out: dict[tuple[str, int], dict[str, Any]] = {}
    if not path.exists():
        return out
    for number, line in enumerate(path.read_text().splitlines(), 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by a stopped run: its episode is run again
        if not isinstance(rec, dict) or not rec.keys() >= RECORD_KEYS:
            raise ConfigError(
                path, "", f"is not an episode record of `evaluate --suite` (needs the keys "
                f"{sorted(RECORD_KEYS)}): move it away or pick another --out", line=number,
            )  # fmt: skip
        key = (rec["file"], int(rec["seed_index"]))
        old = out.get(key)
        if old is None or old["file_sha256"] != rec["file_sha256"] or rec["skipped"]:
            out[key] = rec
        else:
            old["rows"].update(rec["rows"])
    return out


def _missing(
    old: dict[str, Any] | None, path: Path, entries: list[CalibratorEntry], idents: list[str]
) -> list[int]:
    """Indices of the rows still to run for one scenario and seed."""
    if old is None or old["file_sha256"] != file_digest(path):
        return list(range(len(entries)))
    if old["skipped"]:
        return []
    rows = old["rows"]
    return [
        i
        for i, (e, ident) in enumerate(zip(entries, idents, strict=True))
        if e.name not in rows or rows[e.name]["identity"] != ident
    ]


def _free_name(path: Path) -> Path:
    """path, or path with .2, .3, ... before its suffix: never over an earlier set-aside."""
    n, free = 1, path
    while free.exists():
        n += 1
        free = path.with_name(f"{path.stem}.{n}{path.suffix}")
    return free


def run_suite(req: SuiteRequest, log: Log = print) -> Path:
    """Run what is missing; returns the episodes file."""
    commit = git_commit()  # the code this run imports, before anything can change the tree
    # absolute: a Ray worker need not share our cwd
    files = [f.resolve() for f in suite_files(req.suite_dir, req.scenarios)]
    for f in files:
        load_scenario(f)  # bad input fails before any episode runs
    entries = suite_rows(req.include_rl, req.checkpoint)
    idents = [row_identity(e) for e in entries]
    output_dir(req.out_dir, "--out")  # after every input, before any episode
    out = req.out_dir / EPISODES_FILE
    if not req.resume and out.exists():  # set aside, not deleted: a suite run can take hours
        held = sum(1 for line in out.read_text().splitlines() if line.strip())
        if held == 0:
            out.unlink()
        else:
            earlier = _free_name(out.with_name(EARLIER_EPISODES_FILE))
            out.replace(earlier)
            log(
                f"suite: {out} held {held} records of an earlier run: starting over; they are "
                f"kept in {earlier} (move it back to {EPISODES_FILE} and run with --resume to "
                "use them)"
            )
    have = read_records(out)
    jobs = []
    for i in range(req.seeds):
        for f in files:
            todo = _missing(have.get((f.stem, i)), f, entries, idents)
            if todo:
                jobs.append((f, [entries[j] for j in todo], [idents[j] for j in todo], i, commit))
    log(f"suite: {len(files)} scenarios x {req.seeds} seeds, {len(entries)} rows; {len(jobs)} jobs")
    t0 = time.perf_counter()
    with open(out, "a") as fh:

        def write(rec: dict[str, Any], n: int) -> None:
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            log(
                f"[{n}/{len(jobs)}] {rec['file']} seed {rec['seed_index']}"
                + (" skipped" if rec["skipped"] else "")
                + f" ({time.perf_counter() - t0:.0f} s)"
            )

        def checked(job: tuple, rec: dict[str, Any], n: int) -> None:
            old = have.get((job[0].stem, job[3]))
            if not same_world(old, rec):  # the code moved under the kept rows: redo them all
                log(f"{rec['file']} seed {rec['seed_index']}: world changed, rerunning every row")
                rec = run_seed(job[0], entries, idents, job[3], commit)
            write(rec, n)

        with open_engine(EngineSpec(req.engine, req.workers, req.address)) as engine:
            for n, (i, rec) in enumerate(engine.imap(run_seed, jobs, ordered=True), 1):
                checked(jobs[i], rec, n)
    return out


def same_world(old: dict[str, Any] | None, new: dict[str, Any]) -> bool:
    """Rows added to a kept record must have faced the same world: the nominal model's error
    (trace[:, 0], the same for every row of a world) must match. It would not after a change
    to the twin, the pose sampling or the seeding between the two runs."""
    if old is None or old["skipped"] or new["skipped"] or not old["rows"] or not new["rows"]:
        return True
    if old["file_sha256"] != new["file_sha256"]:
        return True  # a full rerun replaces the record anyway
    a = np.asarray(next(iter(old["rows"].values()))["trace_mm"])[:, 0]
    b = np.asarray(next(iter(new["rows"].values()))["trace_mm"])[:, 0]
    return bool(np.array_equal(a, b))


RESULTS_FILE = "suite.json"
TABLE_FILE = "suite.md"


def evaluate_suite(req: SuiteRequest, log: Log = print) -> dict[str, Any]:
    """Run what is missing, then write the summary JSON and the markdown table to out_dir."""
    from fleetcal.experiments.provenance import stamp
    from fleetcal.experiments.suite_markdown import suite_markdown
    from fleetcal.experiments.suite_report import suite_summary

    episodes = run_suite(req, log)
    wanted = {f.stem for f in suite_files(req.suite_dir, req.scenarios)}
    records = {
        k: v for k, v in read_records(episodes).items() if k[0] in wanted and k[1] < req.seeds
    }
    summary = suite_summary(records)
    summary["episode_offset"] = SUITE_EPISODE_OFFSET
    summary["episode_commits"] = sorted({str(r.get("git_commit")) for r in records.values()})
    summary["provenance"] = stamp()
    (req.out_dir / RESULTS_FILE).write_text(json.dumps(summary, indent=1))
    (req.out_dir / TABLE_FILE).write_text(suite_markdown(summary))
    return summary
