"""A candidate row against the strongest classic of each scenario, over rows recorded in
several suite runs (fleetcal evaluate --suite, tools/suite_rows.py), joined per world.

    python tools/strongest_classic.py --candidate v13 --exclude rl \
        runs/defaults_suite50 runs/mix_suite50 runs/rp_suite50 runs/suite50_v13

Every run folder holds an episodes.jsonl in the suite's format. Records are joined on
(scenario file, seed index); a row name already taken by an earlier folder is not read
again, and the reference row (`--reference`, mhe_fading) must have bitwise the same trace in
every folder that records it, so the rows did face the same worlds. Each scenario's strongest
classic is the row, the candidate and `--exclude` left out, with the lowest mean E_T over the
joined seeds; the candidate's E_T over it is the suite's paired ratio with its 95 % CI.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fleetcal.experiments.suite_metrics import paired_ratio
from fleetcal.experiments.suite_report import score_row

Records = dict[tuple[str, int], dict[str, Any]]


class JoinError(ValueError):
    """Runs that cannot be joined (another world, a missing record)."""


def read_run(folder: Path) -> Records:
    path = folder / "episodes.jsonl"
    if not path.is_file():
        raise JoinError(f"{folder}: no episodes.jsonl (expected a suite run folder)")
    out: Records = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        try:
            rec = json.loads(line)
            out[(rec["file"], int(rec["seed_index"]))] = rec
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise JoinError(f"{path}:{n}: not a suite episode record ({exc})") from None
    return out


def join_runs(runs: Sequence[tuple[str, Records]], reference: str) -> Records:
    """One record per world holding every run's rows (the first run's where names repeat);
    only worlds every run recorded, skipped worlds left out."""
    keys = set.intersection(*(set(recs) for _, recs in runs)) if runs else set()
    joined: Records = {}
    for key in sorted(keys):
        first = runs[0][1][key]
        if any(recs[key]["skipped"] for _, recs in runs):
            continue
        rec = {**first, "rows": {}}
        ref = None
        for name, recs in runs:
            other = recs[key]["rows"]
            trace = other.get(reference, {}).get("trace_mm")
            if trace is not None and ref is not None and trace != ref:
                raise JoinError(f"{name}: {key[0]} seed {key[1]}: '{reference}' differs")
            ref = trace if ref is None else ref
            for row, value in other.items():
                rec["rows"].setdefault(row, value)
        joined[key] = rec
    return joined


def strongest(
    records: Records, candidate: str, exclude: Sequence[str] = ()
) -> list[dict[str, Any]]:
    """Per scenario: the strongest classic by mean E_T and the candidate's paired ratio."""
    by_file: dict[str, list[dict[str, Any]]] = {}
    for (file, _), rec in sorted(records.items()):
        by_file.setdefault(file, []).append(rec)
    out = []
    for file, recs in by_file.items():
        rows = set.intersection(*(set(r["rows"]) for r in recs))
        if candidate not in rows:
            raise JoinError(f"{file}: no row '{candidate}' in every record")
        classics = sorted(rows - {candidate, *exclude})
        if not classics:
            raise JoinError(f"{file}: no classic row left to compare with")
        e_t = {row: [score_row(r, row).e_t_mm for r in recs] for row in [*classics, candidate]}
        best = min(classics, key=lambda row: float(np.mean(e_t[row])))
        ratio = paired_ratio(e_t[candidate], e_t[best])
        out.append({"scenario": file, "seeds": len(recs), "strongest": best, **ratio})
    return out


def report(rows: list[dict[str, Any]], candidate: str) -> list[str]:
    lines = [f"{'scenario':<26}{'seeds':>6}  {'strongest classic':<18}{candidate} / it [95 % CI]"]
    for r in rows:
        lo, hi = r["ci95"]
        lines.append(
            f"{r['scenario']:<26}{r['seeds']:>6}  {r['strongest']:<18}"
            f"{r['ratio']:.3f} [{lo:.3f}, {hi:.3f}]"
        )
    ratios = np.array([r["ratio"] for r in rows])
    below = sum(r["ci95"][1] < 1.0 for r in rows)
    lines.append(
        f"geometric mean {float(np.exp(np.mean(np.log(ratios)))):.4f}; below on "
        f"{int((ratios < 1).sum())}/{len(rows)} scenarios, the whole CI below on {below}"
    )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="suite run folders (episodes.jsonl)")
    p.add_argument("--candidate", required=True, help="the row judged (e.g. rl_bank)")
    p.add_argument("--exclude", default="", help="comma list of rows that are not classics")
    p.add_argument("--reference", default="mhe_fading", help="row whose traces must agree")
    a = p.parse_args(argv)
    try:
        runs = [(str(f), read_run(f)) for f in a.runs]
        joined = join_runs(runs, a.reference)
        if not joined:
            raise JoinError("the runs share no recorded world")
        exclude = [x for x in a.exclude.split(",") if x]
        rows = strongest(joined, a.candidate, exclude)
    except JoinError as exc:
        print(f"strongest_classic: {exc}", file=sys.stderr)
        return 2
    print("\n".join(report(rows, a.candidate)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
