"""Resuming a suite run: kept rows are merged only when they faced the same world."""

import json

from fleetcal.experiments.suite import read_records, same_world


def _rec(initial: float, rows: tuple[str, ...], sha: str = "s") -> dict:
    return {
        "file": "f",
        "file_sha256": sha,
        "seed_index": 0,
        "skipped": None,
        "rows": {r: {"identity": r, "trace_mm": [[initial, 0.2]], "update_ms": 1.0} for r in rows},
    }


def test_same_world_compares_the_nominal_error():
    assert same_world(_rec(3.1, ("lm",)), _rec(3.1, ("rl",)))
    assert not same_world(_rec(3.1, ("lm",)), _rec(3.2, ("rl",)))
    assert same_world(None, _rec(3.2, ("rl",)))


def test_records_merge_rows_and_skip_a_torn_last_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    lines = [json.dumps(_rec(3.1, ("lm", "ekf"))), json.dumps(_rec(3.1, ("rl",)))]
    path.write_text("\n".join(lines) + '\n{"file": "f", "seed')
    recs = read_records(path)
    assert set(recs[("f", 0)]["rows"]) == {"lm", "ekf", "rl"}
    # a record of an edited scenario file replaces the old one instead of merging into it
    path.write_text("\n".join([lines[0], json.dumps(_rec(3.1, ("rl",), sha="t"))]) + "\n")
    assert set(read_records(path)[("f", 0)]["rows"]) == {"rl"}
