"""`fleetcal tune`: the classic calibrators' tuning grid searched per scenario, scored exactly
as the regime suite's oracle row scores it, so the two always name the same grid point.

Objective: mean E_T (Eq. 13) over the paired suite seeds (episode 900000 + i, suite.py), each
seed one suite record (run_seed, traces rounded as the suite rounds them) scored by
suite_report.score_row; lowest wins, the first grid point on a tie (pick_oracle). A seed whose
world cannot be built is skipped for every grid point. The search itself runs on Ray Tune
(tune_ray.py); this module holds what does not need Ray: the grid, one trial, the choice.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_schema import CalibratorEntry
from fleetcal.experiments.suite import SUITE_EPISODE_OFFSET, file_digest, row_identity, run_seed
from fleetcal.experiments.suite_metrics import pick_oracle
from fleetcal.experiments.suite_report import score_row
from fleetcal.experiments.world_cache import WorldCache
from fleetcal.policies.tuning_grid import DEFAULT_CLASSICS, oracle_grid

TRIALS_FILE = "trials.jsonl"
BEST_FILE = "best.json"
SCHEMA = "fleetcal.tune/1"


@dataclass(frozen=True)
class TuneRequest:
    scenarios: list[Path]
    out_dir: Path
    seeds: int = 50
    kinds: list[str] | None = None  # None: every classic kind of the grid
    workers: int = 1  # CPUs of a local Ray cluster
    address: str | None = None  # an existing Ray cluster


def grid(kinds: Sequence[str] | None = None) -> list[CalibratorEntry]:
    """The suite oracle's candidates in its order (defaults first), of the given kinds."""
    entries = [*DEFAULT_CLASSICS, *oracle_grid()]
    known = list(dict.fromkeys(e.kind for e in entries))
    unknown = [k for k in kinds or () if k not in known]
    if unknown:
        raise ConfigError(None, "--kinds", f"expected kinds from {known}, got {unknown}")
    return [e for e in entries if not kinds or e.kind in kinds]


# The worlds this process has simulated: the trials of one scenario share them (world_cache).
_worlds = WorldCache()


def run_trial(scenario: str, row: dict[str, Any], seeds: int, commit: str) -> dict[str, Any]:
    """One grid point on one scenario over seeds 0..seeds-1: E_T per seed (None: skipped)."""
    entry = CalibratorEntry(**row)
    ident = row_identity(entry)
    t0 = time.perf_counter()
    per_seed: list[float | None] = []
    _worlds.fit(seeds)
    for i in range(seeds):
        rec = run_seed(Path(scenario), [entry], [ident], i, commit, worlds=_worlds)
        per_seed.append(None if rec["skipped"] else score_row(rec, entry.name).e_t_mm)
    kept = [v for v in per_seed if v is not None]
    return {
        "e_t_mm": float(np.mean(kept)) if kept else None,
        "e_t_mm_per_seed": per_seed,
        "wall_s": time.perf_counter() - t0,
    }


def choose(trials: list[dict[str, Any]], rows: list[CalibratorEntry]) -> dict[str, Any]:
    """Per scenario: the best grid point overall (what the suite calls `oracle`) and the best
    of each kind, over the seeds where every grid point ran."""
    out: dict[str, Any] = {}
    for scenario in dict.fromkeys(t["scenario"] for t in trials):
        by_row = {t["row"]["name"]: t for t in trials if t["scenario"] == scenario}
        first = next(iter(by_row.values()))["e_t_mm_per_seed"]
        seeds = [
            i
            for i in range(len(first))
            if all(t["e_t_mm_per_seed"][i] is not None for t in by_row.values())
        ]
        e_t = {
            r.name: [by_row[r.name]["e_t_mm_per_seed"][i] for i in seeds]
            for r in rows
            if r.name in by_row
        }

        def best_of(names: list[str], e_t: dict = e_t, by_row: dict = by_row) -> dict[str, Any]:
            name = pick_oracle({n: e_t[n] for n in names})
            vals = e_t[name]
            return {**by_row[name]["row"], "e_t_mm": float(np.mean(vals))}  # as suite's stat

        kinds = dict.fromkeys(r.kind for r in rows if r.name in e_t)
        out[Path(scenario).stem] = {
            "file": scenario,
            "seeds": seeds,
            "skipped_seeds": [i for i in range(len(first)) if i not in seeds],
            "best": best_of(list(e_t)) if seeds else None,
            "best_per_kind": {
                k: best_of([r.name for r in rows if r.kind == k and r.name in e_t])
                for k in kinds
                if seeds
            },
        }
    return out


def all_jobs(req: TuneRequest, rows: list[CalibratorEntry]) -> list[dict[str, Any]]:
    """One job per (scenario file, grid point), in the search's order, with what else its
    score depends on: the file's bytes and the code's sources (a --resume keeps a trial
    only while both are the same)."""
    from fleetcal.experiments.run_journal import code_digest

    code = code_digest()
    out = []
    for p in req.scenarios:
        digest = file_digest(Path(p))
        for r in rows:
            row = r.model_dump(mode="json")
            out.append(
                {"scenario": str(p.resolve()), "row": row, "file_sha256": digest, "code": code}
            )
    return out


JOB_KEYS = ("scenario", "row", "file_sha256", "code")


def kept_trials(
    req: TuneRequest, jobs: list[dict[str, Any]]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], int]:
    """(trials of out_dir/trials.jsonl this search can keep, jobs still to run, how many
    trials there are of another search: another grid, seed count, file or code): a trial is
    kept for the same scenario file (path and bytes), grid point, seed count and code. A
    trial is a pure function of those: `--resume` after Ctrl-C runs only the rest."""
    path = req.out_dir / TRIALS_FILE
    kept: dict[str, dict[str, Any]] = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        lines = []
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "--resume", f"cannot read the trials: {exc}") from None
    wanted = {json.dumps(j, sort_keys=True): j for j in jobs}
    other = 0
    for number, line in enumerate(lines, 1):
        try:
            t = json.loads(line)
            key = json.dumps({k: t.get(k) for k in JOB_KEYS}, sort_keys=True)
            seeds = t["seeds"]
        except (ValueError, TypeError, KeyError):
            raise ConfigError(
                path, "--resume", "is not a trials file of `fleetcal tune`", line=number
            ) from None
        if key in wanted and seeds == req.seeds:
            kept[key] = t
        else:
            other += 1
    return list(kept.values()), [j for k, j in wanted.items() if k not in kept], other


def write_trials(req: TuneRequest, trials: list[dict[str, Any]]) -> None:
    """trials.jsonl: every finished trial, its config and score, in the grid's order."""
    req.out_dir.mkdir(parents=True, exist_ok=True)
    tmp = req.out_dir / (TRIALS_FILE + ".tmp")
    with open(tmp, "w") as fh:
        for t in sorted(trials, key=lambda t: (t["scenario"], t["index"])):
            fh.write(json.dumps(t) + "\n")
    tmp.replace(req.out_dir / TRIALS_FILE)


def write_search(
    req: TuneRequest, rows: list[CalibratorEntry], trials: list[dict[str, Any]]
) -> dict[str, Any]:
    """trials.jsonl (every trial: its config and score) and best.json (the choice)."""
    from fleetcal.experiments.provenance import stamp

    write_trials(req, trials)
    doc = {
        "schema": SCHEMA,
        "objective": "lowest mean E_T (Eq. 13) over the paired suite seeds, as the suite oracle",
        "seeds": req.seeds,
        "episode_offset": SUITE_EPISODE_OFFSET,
        "grid": [r.model_dump(mode="json") for r in rows],
        "scenarios": choose(trials, rows),
        "provenance": stamp(),
    }
    (req.out_dir / BEST_FILE).write_text(json.dumps(doc, indent=1))
    return doc
