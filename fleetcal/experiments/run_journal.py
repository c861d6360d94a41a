"""A run's finished episodes, one JSON line each as they finish, so a run stopped by Ctrl-C,
a closed terminal or a killed job keeps them: `fleetcal run --resume` runs only the rest.

Every episode is seeded by (scenario seed, episode index) alone, so an episode run now is the
episode the stopped run would have run; a record is kept only for the same run identity (the
resolved scenario, each calibrator's row identity with its checkpoint bytes, the code's commit
and package versions). The file sits beside results.json and goes once results.json is
written.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import IO, Any

from fleetcal.cells.errors import ConfigError
from fleetcal.cells.scenario_schema import CalibratorEntry, Scenario
from fleetcal.experiments.provenance import git_commit, package_versions
from fleetcal.experiments.suite import row_identity

JOURNAL_FILE = "episodes.partial.jsonl"
JOURNAL_SCHEMA = "fleetcal.run-episode/1"
LINE_KEYS = frozenset({"schema", "run", "record"})


def run_identity(scenario: Scenario, entries: list[CalibratorEntry]) -> str:
    """What two runs must share for one's episodes to stand in for the other's."""
    ident = {
        "scenario": scenario.model_dump(mode="json"),
        "rows": [[e.name, row_identity(e)] for e in entries],
        "code": git_commit(),
        "versions": package_versions(),
    }
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:24]


def read_journal(path: Path, identity: str) -> tuple[dict[tuple[str, int], dict], int]:
    """(calibrator, episode) -> record of this run identity, and how many lines belong to
    another run. A line cut short (the run stopped mid-write) is ignored: its episode runs
    again."""
    kept: dict[tuple[str, int], dict] = {}
    other = 0
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return kept, other
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "--resume", f"cannot read the journal: {exc}") from None
    for number, line in enumerate(text.splitlines(), 1):
        try:
            doc = json.loads(line)
        except json.JSONDecodeError:
            continue
        if (
            not isinstance(doc, dict)
            or not doc.keys() >= LINE_KEYS
            or doc["schema"] != JOURNAL_SCHEMA
            or not isinstance(doc["record"], dict)
        ):
            raise ConfigError(
                path, "", f"is not a journal of `fleetcal run` (each line {sorted(LINE_KEYS)}, "
                f"schema {JOURNAL_SCHEMA!r}): move it away or pick another --out", line=number,
            )  # fmt: skip
        if doc["run"] != identity:
            other += 1
            continue
        rec = doc["record"]
        kept[(str(rec.get("calibrator")), int(rec.get("episode", -1)))] = rec
    return kept, other


class RunJournal:
    """Appends each finished episode's record to out_dir/JOURNAL_FILE, flushed at once."""

    def __init__(self, out_dir: Path, identity: str, resume: bool) -> None:
        """resume: keep the records of this identity already there (self.kept); otherwise
        the file starts empty. self.held counts the lines found without --resume, and
        self.other the lines of another run found with it."""
        self.path = Path(out_dir) / JOURNAL_FILE
        self.identity = identity
        self.kept: dict[tuple[str, int], dict] = {}
        self.held = self.other = 0
        if resume:
            self.kept, self.other = read_journal(self.path, identity)
        elif self.path.is_file():
            self.held = _lines(self.path)
        self._fh: IO[str] | None = None
        self._resume = resume

    def open(self) -> None:
        """Start writing: the kept records first (a journal of other runs' lines is
        rewritten without them), then each add()."""
        try:
            self._fh = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 (closed in close)
            for rec in self.kept.values():
                self._write(rec)
        except OSError as exc:
            raise ConfigError(self.path, "--out", f"cannot write the journal: {exc}") from None

    def add(self, record: dict[str, Any]) -> None:
        if self._fh is None:
            raise RuntimeError("open() the journal first")
        try:
            self._write(record)
        except OSError as exc:
            raise ConfigError(self.path, "--out", f"cannot write the journal: {exc}") from None

    def _write(self, record: dict[str, Any]) -> None:
        assert self._fh is not None
        line = {"schema": JOURNAL_SCHEMA, "run": self.identity, "record": record}
        self._fh.write(json.dumps(line) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def remove(self) -> None:
        """The run is written whole (results.json): its journal is no longer needed."""
        self.close()
        self.path.unlink(missing_ok=True)


def _lines(path: Path) -> int:
    try:
        return sum(1 for line in path.read_text(encoding="utf-8").splitlines() if line.strip())
    except (OSError, UnicodeDecodeError):
        return 0
